//! The `mobile_base` reader of `moca::readers` under libFuzzer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Some(r) = moca::readers::reader("mobile_base") {
        (r.read)(data);
    }
});
