//! What a receiver reads from shared memory: arbitrary bytes as a header and the slice behind
//! it, through the checks every process makes before it uses them (`sa2co_ipc::decode`, the
//! enumerations, the text of a swap request).
#![no_main]

use libfuzzer_sys::fuzz_target;
use sa2co_ipc::msg::{CommandHeader, SolveRequestHeader, StateHeader, SwapRequest};
use sa2co_ipc::{decode, Reason, Source};

/// A header from the first bytes (every field of these headers is an integer or a float, so
/// any bit pattern is a value), and the rest as f64s.
fn split<H: Copy + Default>(data: &[u8]) -> Option<(H, Vec<f64>)> {
    let n = std::mem::size_of::<H>();
    if data.len() < n {
        return None;
    }
    let mut h = H::default();
    // SAFETY: H is a plain #[repr(C)] struct of integers and floats; the bytes fill it whole.
    unsafe { std::ptr::copy_nonoverlapping(data.as_ptr(), (&mut h as *mut H).cast::<u8>(), n) };
    let v = data[n..].chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    Some((h, v))
}

fuzz_target!(|data: &[u8]| {
    let Some((&kind, data)) = data.split_first() else { return };
    match kind % 4 {
        0 => {
            if let Some((h, v)) = split::<StateHeader>(data) {
                if let Ok(obs) = decode::state_obs(&h, &v) {
                    assert_eq!(obs.len(), h.n_obs as usize);
                }
            }
        }
        1 => {
            if let Some((h, v)) = split::<SolveRequestHeader>(data) {
                if let Ok(s) = decode::solve_request(&h, &v) {
                    assert_eq!(s.lo.len(), h.n_ess as usize);
                }
            }
        }
        2 => {
            if let Some((h, _)) = split::<CommandHeader>(data) {
                let _ = (Source::from_u8(h.source), Reason::from_u8(h.reason), Reason::from_u8(h.hold_reason), h.meta.is_for(1));
            }
        }
        _ => {
            if let Some((r, _)) = split::<SwapRequest>(data) {
                let _ = r.agent.as_str().len();
            }
        }
    }
});
