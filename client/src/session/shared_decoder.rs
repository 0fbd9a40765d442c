//! Statistical decoder tables shared by the sessions of one process that open the same model.
//! The tables (codebooks, cone per σ_n class) are immutable and tens of kilobytes; a process
//! running many sessions (`cas-bench load` runs hundreds) otherwise keeps a copy per
//! session, and decoding each arriving node missed the cache on its own copy's codebook.

use std::sync::{Arc, Mutex, Weak};

use cas_protocol::quant::ModelCodec;
use cas_protocol::sp::SpDecoder;

/// Codecs seen by live sessions, with their decoders; dead entries are dropped on each call.
static SHARED: Mutex<Vec<(ModelCodec, Weak<SpDecoder>)>> = Mutex::new(Vec::new());

/// The decoder for `codec`, shared with any live session of an equal codec.
pub fn sp_decoder(codec: &ModelCodec) -> Arc<SpDecoder> {
    // A poisoned lock only means another session panicked while looking; decode unshared.
    let Ok(mut shared) = SHARED.lock() else {
        return Arc::new(SpDecoder::new(codec));
    };
    shared.retain(|(_, weak)| weak.strong_count() > 0);
    if let Some(decoder) = shared
        .iter()
        .filter(|(c, _)| c == codec)
        .find_map(|(_, weak)| weak.upgrade())
    {
        return decoder;
    }
    let decoder = Arc::new(SpDecoder::new(codec));
    shared.push((codec.clone(), Arc::downgrade(&decoder)));
    decoder
}
