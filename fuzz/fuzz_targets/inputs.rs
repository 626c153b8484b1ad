//! libFuzzer over scenes and mesh files: the first byte picks a scene, an
//! OBJ or an STL (`blaze_host::fuzzing::any`). A panic, or an error that is
//! not an input error, is a crash.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Err(why) = blaze_host::fuzzing::any(data) {
        panic!("{why}");
    }
});
