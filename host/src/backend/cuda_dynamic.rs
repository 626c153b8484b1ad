//! The CUDA backend's dynamic-parallelism narrow phase (see
//! [`blaze_kernels::dynamic`]): finding the device runtime, linking the
//! dynamic PTX module with it, the phase's buffers and argument blocks.

use std::ffi::{c_void, CString};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use blaze_kernels::args::{DevPtr, StatePtrs};
use blaze_kernels::dynamic::{DynArgs, PARENT_BLOCK};
use blaze_kernels::forces::{PairForce, MAX_CANDIDATES};
use cudarc::driver::{sys, CudaStream, DriverError};

use super::device_buf::DeviceBuf;

/// Where `libcudadevrt.a` is: under `CUDA_PATH`, then `CUDA_HOME`, then the
/// usual install locations.
pub fn find_cudadevrt() -> Option<PathBuf> {
    const SUBDIRS: [&str; 4] = [
        "lib64",
        "lib",
        "targets/x86_64-linux/lib",
        "targets/sbsa-linux/lib",
    ];
    let mut roots: Vec<PathBuf> = ["CUDA_PATH", "CUDA_HOME"]
        .iter()
        .filter_map(std::env::var_os)
        .map(PathBuf::from)
        .collect();
    roots.push(PathBuf::from("/usr/local/cuda"));
    // Versioned installs, newest name first.
    if let Ok(dir) = std::fs::read_dir("/usr/local") {
        let mut versioned: Vec<PathBuf> = dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("cuda-"))
            })
            .collect();
        versioned.sort();
        roots.extend(versioned.into_iter().rev());
    }
    roots.push(PathBuf::from("/opt/cuda"));
    let mut candidates: Vec<PathBuf> = roots
        .iter()
        .flat_map(|r| {
            SUBDIRS
                .iter()
                .map(move |s| r.join(s).join("libcudadevrt.a"))
        })
        .collect();
    candidates.push(PathBuf::from("/usr/lib/x86_64-linux-gnu/libcudadevrt.a"));
    candidates.into_iter().find(|p| p.is_file())
}

/// The environment variable that sets the registers a thread of the
/// dynamic module may use (the JIT's `CU_JIT_MAX_REGISTERS`): a number, or
/// `none` for the JIT's own choice. It caps every kernel of the module.
pub const MAX_REGISTERS_VAR: &str = "BLAZE_MAX_REGISTERS";

/// The cap where [`MAX_REGISTERS_VAR`] is unset. Left to the JIT, the
/// polyhedron pair kernel takes 255 registers and runs at 12.5 %
/// occupancy (Nsight Compute, 2026-12-15); at 128 the spills cost less
/// than the latency the doubled warps hide. Dense beds of 10^5 and 10^6
/// prisms and 16- and 32-face pebbles ran 1.3-1.55x faster at 128 on an
/// H100, and the settled million-prism bed 1.34x on an H200; no shape was
/// slower (bench/RESULTS.md).
pub const DEFAULT_MAX_REGISTERS: u32 = 128;

/// [`MAX_REGISTERS_VAR`]'s value: a whole number from 16 to 255 (the
/// architectural limit), `none` (no cap: `None`), or an error naming the
/// variable and the value.
pub fn parse_max_registers(value: &str) -> Result<Option<u32>, String> {
    let value_t = value.trim();
    if value_t.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    match value_t.parse::<u32>() {
        Ok(n) if (16..=255).contains(&n) => Ok(Some(n)),
        _ => Err(format!(
            "{MAX_REGISTERS_VAR} = {value:?}: expected a whole number of registers from 16 to 255, or none"
        )),
    }
}

/// Links `ptx` with the device runtime into a cubin for the current
/// context's device, with at most `max_registers` a thread where given.
/// The error carries the linker's log.
pub fn link_with_devrt(
    ptx: &str,
    devrt: &Path,
    max_registers: Option<u32>,
) -> Result<Vec<u8>, String> {
    let ptx = CString::new(ptx).map_err(|_| "the PTX has a NUL byte".to_string())?;
    let lib = CString::new(devrt.to_string_lossy().as_bytes())
        .map_err(|_| format!("{} has a NUL byte in its path", devrt.display()))?;
    let name = CString::new("blaze_kernels_dynamic").map_err(|e| e.to_string())?;
    let mut log = vec![0u8; 8192];
    let mut opts = vec![
        sys::CUjit_option::CU_JIT_ERROR_LOG_BUFFER,
        sys::CUjit_option::CU_JIT_ERROR_LOG_BUFFER_SIZE_BYTES,
    ];
    let mut vals = vec![log.as_mut_ptr() as *mut c_void, log.len() as *mut c_void];
    if let Some(n) = max_registers {
        // The driver reads an unsigned int option from the pointer's bits.
        opts.push(sys::CUjit_option::CU_JIT_MAX_REGISTERS);
        vals.push(n as usize as *mut c_void);
    }
    let check = |r: sys::CUresult, what: &str, log: &[u8]| -> Result<(), String> {
        if r == sys::CUresult::CUDA_SUCCESS {
            return Ok(());
        }
        let end = log.iter().position(|&b| b == 0).unwrap_or(log.len());
        Err(format!(
            "{what} failed ({r:?}): {}",
            String::from_utf8_lossy(&log[..end]).trim()
        ))
    };
    // SAFETY: the option arrays, the log buffer and the C strings outlive
    // the link state, which is destroyed before return; the cubin is copied
    // out before that.
    unsafe {
        let mut state: sys::CUlinkState = std::ptr::null_mut();
        let r = sys::cuLinkCreate_v2(
            opts.len() as u32,
            opts.as_mut_ptr(),
            vals.as_mut_ptr(),
            &mut state,
        );
        check(r, "cuLinkCreate", &log)?;
        let out = (|| {
            let r = sys::cuLinkAddData_v2(
                state,
                sys::CUjitInputType::CU_JIT_INPUT_PTX,
                ptx.as_ptr() as *mut c_void,
                ptx.as_bytes_with_nul().len(),
                name.as_ptr(),
                0,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            );
            check(r, "adding the dynamic PTX", &log)?;
            let r = sys::cuLinkAddFile_v2(
                state,
                sys::CUjitInputType::CU_JIT_INPUT_LIBRARY,
                lib.as_ptr(),
                0,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            );
            check(r, &format!("adding {}", devrt.display()), &log)?;
            let mut cubin: *mut c_void = std::ptr::null_mut();
            let mut size = 0usize;
            let r = sys::cuLinkComplete(state, &mut cubin, &mut size);
            check(r, "cuLinkComplete", &log)?;
            Ok(std::slice::from_raw_parts(cubin as *const u8, size).to_vec())
        })();
        sys::cuLinkDestroy(state);
        out
    }
}

/// The dynamic phase's buffers, and its argument block for each of the two
/// state buffers the sort alternates between, on the device.
pub struct DynamicPhase {
    _cand: DeviceBuf<u32>,
    _n_cand: DeviceBuf<u32>,
    _pair_list: DeviceBuf<u32>,
    _block_count: DeviceBuf<u32>,
    _pair_out: DeviceBuf<PairForce<f32>>,
    pub failures: DeviceBuf<u32>,
    /// The blocks, by state parity.
    args: [DeviceBuf<DynArgs>; 2],
    /// Child grids per step at most: one per parent block.
    pub parent_blocks: usize,
}

impl DynamicPhase {
    /// `base` holds the state, tables and sums of parity 0; `states` the
    /// state pointers of both parities. The phase's own buffers are filled
    /// in here.
    pub fn new(
        stream: &Arc<CudaStream>,
        n: usize,
        base: DynArgs,
        states: [StatePtrs; 2],
    ) -> Result<Self, DriverError> {
        let k = MAX_CANDIDATES;
        let parent_blocks = n.div_ceil(PARENT_BLOCK as usize).max(1);
        let cand = DeviceBuf::zeros(stream, n * k)?;
        let n_cand = DeviceBuf::zeros(stream, n)?;
        let pair_list = DeviceBuf::zeros(stream, parent_blocks * PARENT_BLOCK as usize * k)?;
        let block_count = DeviceBuf::zeros(stream, parent_blocks)?;
        let pair_out = DeviceBuf::zeros(stream, n * k)?;
        let failures = DeviceBuf::zeros(stream, 1)?;
        let block = |state: StatePtrs| DynArgs {
            state,
            cand: cand.ptr(stream),
            n_cand: n_cand.ptr(stream),
            pair_list: pair_list.ptr(stream),
            block_count: block_count.ptr(stream),
            pair_out: pair_out.ptr(stream),
            failures: failures.ptr(stream),
            ..base
        };
        let [s0, s1] = states;
        let args = [
            DeviceBuf::upload(stream, &[block(s0)])?,
            DeviceBuf::upload(stream, &[block(s1)])?,
        ];
        Ok(DynamicPhase {
            _cand: cand,
            _n_cand: n_cand,
            _pair_list: pair_list,
            _block_count: block_count,
            _pair_out: pair_out,
            failures,
            args,
            parent_blocks,
        })
    }

    /// The device address of the block for state parity `parity`.
    pub fn args(&self, parity: usize, stream: &Arc<CudaStream>) -> DevPtr<DynArgs> {
        self.args[parity & 1].ptr(stream)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn register_caps_outside_16_to_255_are_refused_by_name() {
        assert_eq!(parse_max_registers("128"), Ok(Some(128)));
        assert_eq!(parse_max_registers(" 16 "), Ok(Some(16)));
        assert_eq!(parse_max_registers("255"), Ok(Some(255)));
        assert_eq!(parse_max_registers("none"), Ok(None));
        assert_eq!(parse_max_registers(" None "), Ok(None));
        for bad in ["15", "256", "0", "-64", "12.5", "many", "", "nonee"] {
            let e = parse_max_registers(bad).expect_err(bad);
            assert!(
                e.contains(MAX_REGISTERS_VAR) && e.contains(&format!("{bad:?}")),
                "{e}"
            );
        }
    }
}
