//! Typed device buffers for the CUDA backend: an array of a kernels' `Pod`
//! type (which cudarc cannot be taught to name, the orphan rule keeping its
//! `DeviceRepr` for its own types), held as bytes with its length, and the
//! typed pointer ([`DevPtr`]) that argument blocks carry.

use std::marker::PhantomData;
use std::sync::Arc;

use blaze_kernels::args::DevPtr;
use bytemuck::Pod;
use cudarc::driver::{CudaSlice, CudaStream, DevicePtr, DriverError, PinnedHostSlice};

pub struct DeviceBuf<T> {
    raw: CudaSlice<u8>,
    len: usize,
    _t: PhantomData<T>,
}

impl<T: Pod> DeviceBuf<T> {
    /// A copy of `data` on the device (an empty one still allocates one
    /// element, so that every table has an address).
    pub fn upload(stream: &Arc<CudaStream>, data: &[T]) -> Result<Self, DriverError> {
        let raw = if data.is_empty() {
            stream.alloc_zeros::<u8>(std::mem::size_of::<T>().max(4))?
        } else {
            stream.clone_htod(bytemuck::cast_slice::<T, u8>(data))?
        };
        Ok(DeviceBuf {
            raw,
            len: data.len(),
            _t: PhantomData,
        })
    }

    /// `len` zeroed elements (at least one allocated).
    pub fn zeros(stream: &Arc<CudaStream>, len: usize) -> Result<Self, DriverError> {
        let raw = stream.alloc_zeros::<u8>(len.max(1) * std::mem::size_of::<T>().max(1))?;
        Ok(DeviceBuf {
            raw,
            len,
            _t: PhantomData,
        })
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn ptr(&self, stream: &Arc<CudaStream>) -> DevPtr<T> {
        let (p, _sync) = self.raw.device_ptr(stream);
        DevPtr::new(p)
    }

    /// The first `len` elements, copied back.
    pub fn download(&self, stream: &Arc<CudaStream>) -> Result<Vec<T>, DriverError> {
        Ok(self.elements(&stream.clone_dtoh(&self.raw)?))
    }

    /// The first `len` elements of the buffer's bytes `raw` as read back.
    fn elements(&self, raw: &[u8]) -> Vec<T> {
        let mut out = vec![T::zeroed(); self.len];
        let dst = bytemuck::cast_slice_mut::<T, u8>(&mut out);
        let n = dst.len().min(raw.len());
        dst[..n].copy_from_slice(&raw[..n]);
        out
    }

    /// Page-locked host memory the size of this buffer, for
    /// [`Self::copy_to_pinned`] and [`Self::read_pinned`].
    pub fn pinned_host(
        &self,
        stream: &Arc<CudaStream>,
    ) -> Result<PinnedHostSlice<u8>, DriverError> {
        // SAFETY: the memory is unset until a copy fills it, and it is read
        // only after one (`read_pinned`, once the copy's event completed).
        // Not write-combined: the host reads it.
        unsafe {
            stream
                .context()
                .alloc_pinned_with_flags::<u8>(self.raw.len(), 0)
        }
    }

    /// Overwrites the array in place (its address stays, so captured graphs
    /// stay valid); `data` has at most `len` elements.
    pub fn write(&mut self, stream: &Arc<CudaStream>, data: &[T]) -> Result<(), DriverError> {
        let bytes = bytemuck::cast_slice::<T, u8>(&data[..data.len().min(self.len)]);
        if bytes.is_empty() {
            return Ok(());
        }
        let mut view = self.raw.slice_mut(..bytes.len());
        stream.memcpy_htod(bytes, &mut view)
    }

    pub fn zero(&mut self, stream: &Arc<CudaStream>) -> Result<(), DriverError> {
        stream.memset_zeros(&mut self.raw)
    }

    /// Queues the copy of the buffer into `host` ([`Self::pinned_host`]
    /// of this buffer) on `stream`, behind the work before it: it runs at
    /// the link's speed, with no staging buffer or page faults of the
    /// driver's, and the host goes on meanwhile.
    pub fn copy_to_pinned(
        &self,
        stream: &Arc<CudaStream>,
        host: &mut PinnedHostSlice<u8>,
    ) -> Result<(), DriverError> {
        stream.memcpy_dtoh(&self.raw, host)
    }

    /// The buffer's elements from `host`, which [`Self::copy_to_pinned`]
    /// filled: the caller waits for the copy first (an event recorded
    /// after it; with event tracking off, as the CUDA backend runs, the
    /// slice's own event is never recorded).
    pub fn read_pinned(&self, host: &PinnedHostSlice<u8>) -> Result<Vec<T>, DriverError> {
        Ok(self.elements(host.as_slice()?))
    }
}
