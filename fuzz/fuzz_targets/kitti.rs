//! The `kitti` reader of `moca::readers` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(r) = moca::readers::reader("kitti") {
        (r.read)(data);
    }
});
