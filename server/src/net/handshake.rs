//! The stream headers every connection opens with (`cas_protocol::stream_header`), before
//! the session reads any message: the client's is checked, this server's is sent back.

use std::net::SocketAddr;

use cas_protocol::msg::{ErrorCode, PROTOCOL_VERSION};
use cas_protocol::stream_header::{self, HeaderError};
use tokio::time::timeout;

use super::ServerState;
use super::session::error_msg;
use super::transport::Transport;

/// Reads the client's stream header and answers with this server's; `false` ends the
/// connection. A client of another version gets the header anyway, so it can name both
/// versions; a peer that sent no header at all (a client from before the header, or another
/// protocol) gets one framed Error in the message encoding every version shares.
pub(super) async fn exchange_headers<T: Transport>(
    transport: &mut T,
    state: &ServerState,
    peer: SocketAddr,
    transport_name: &'static str,
) -> bool {
    let received = match timeout(state.limits.handshake_timeout, transport.recv_header()).await {
        Err(_) => {
            tracing::debug!(%peer, transport_name, "no stream header within the handshake timeout");
            return false;
        }
        Ok(Ok(None)) => return false,
        Ok(Err(e)) => {
            tracing::debug!(%peer, transport_name, "reading the stream header: {e}");
            return false;
        }
        Ok(Ok(Some(received))) => received,
    };
    let (bytes, wire_bytes) = received;
    state.metrics.add_received(wire_bytes);
    let verdict = stream_header::check(&bytes);
    if let Err(HeaderError::NotThisProtocol { .. }) = verdict {
        tracing::info!(%peer, transport_name, "refused: no stream header");
        state.metrics.error(ErrorCode::BadVersion);
        let text = format!(
            "this server speaks protocol version {PROTOCOL_VERSION} and expects its stream \
             header first; the client is older or speaks another protocol"
        );
        if let Ok(sent) = transport
            .send(&error_msg(ErrorCode::BadVersion, text))
            .await
        {
            state.metrics.add_sent(sent);
        }
        return false;
    }
    match transport.send_header(stream_header::header()).await {
        Ok(sent) => state.metrics.add_sent(sent),
        Err(e) => {
            tracing::debug!(%peer, transport_name, "sending the stream header: {e}");
            return false;
        }
    }
    match verdict {
        Ok(_) => true,
        Err(e) => {
            tracing::info!(%peer, transport_name, "refused: {e}");
            state.metrics.error(ErrorCode::BadVersion);
            false
        }
    }
}
