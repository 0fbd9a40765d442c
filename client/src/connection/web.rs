//! Browser client transport: the page's own `WebSocket` (web-sys), one binary message per
//! protocol payload after the stream headers, exactly as the server's `/ws` speaks it. The browser runs it on its event
//! loop, so nothing here blocks or polls: the socket's callbacks decode each message into an
//! inbox the viewer drains once a frame, and call a waker so the viewer repaints (and drains)
//! as soon as something arrives. Bytes are counted as payload plus the WebSocket frame header
//! of each message (the browser hides the frames themselves), so figures compare with the
//! native transports' socket counters up to the one-off HTTP upgrade.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use cas_protocol::msg::{
    ClientMsg, DecodeError, EncodeError, ServerMsg, decode_server, encode_client,
};
use cas_protocol::stream_header::{self, HeaderError};
use js_sys::{ArrayBuffer, Uint8Array};
use thiserror::Error;
use wasm_bindgen::JsCast;
use wasm_bindgen::closure::Closure;
use web_sys::{BinaryType, CloseEvent, Event, MessageEvent, WebSocket};

/// Why a message could not be exchanged.
#[derive(Debug, Error)]
pub enum ConnError {
    #[error("bad server address {0:?}: expected ws://HOST:PORT/PATH or wss://HOST:PORT/PATH")]
    BadUrl(String),
    #[error("websocket: {0}")]
    WebSocket(String),
    #[error("server sent an undecodable message: {0}")]
    Decode(#[from] DecodeError),
    #[error(transparent)]
    Encode(#[from] EncodeError),
    #[error("server sent a text WebSocket message")]
    TextMessage,
    #[error("the connection is not open yet")]
    NotOpen,
    #[error("connection closed by the server")]
    Closed,
    #[error("server's stream header: {0}")]
    Header(#[from] HeaderError),
}

/// Where the socket is in its life.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum LinkState {
    #[default]
    Connecting,
    Open,
    /// `code` is the close code (1006: the connection dropped without a close frame).
    Closed {
        code: u16,
        reason: String,
    },
}

#[derive(Default)]
struct Inbox {
    state: LinkState,
    /// The server's stream header arrived and matched; messages follow it.
    header_seen: bool,
    /// Wire bytes of this end's header, sent from the open callback.
    header_bytes_out: u64,
    messages: VecDeque<Result<ServerMsg, ConnError>>,
    bytes_in: u64,
    messages_in: u64,
}

/// Called after every socket event, so the owner can schedule a frame.
pub type Waker = Rc<dyn Fn()>;

/// One WebSocket connection to the server. Dropping it closes the socket.
pub struct WebConnection {
    socket: WebSocket,
    inbox: Rc<RefCell<Inbox>>,
    url: String,
    bytes_out: u64,
    // Kept alive for as long as the socket may call them.
    _on_open: Closure<dyn FnMut(Event)>,
    _on_message: Closure<dyn FnMut(MessageEvent)>,
    _on_close: Closure<dyn FnMut(CloseEvent)>,
    _on_error: Closure<dyn FnMut(Event)>,
}

impl std::fmt::Debug for WebConnection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebConnection")
            .field("url", &self.url)
            .field("state", &self.state())
            .field("bytes_in", &self.bytes_in())
            .field("bytes_out", &self.bytes_out)
            .finish()
    }
}

/// Header bytes of one unfragmented WebSocket frame carrying `payload` bytes
/// (RFC 6455 §5.2; client frames add a 4-byte mask).
pub fn ws_frame_header_bytes(payload: usize, masked: bool) -> u64 {
    let length = match payload {
        0..=125 => 0,
        126..=65535 => 2,
        _ => 8,
    };
    2 + length + if masked { 4 } else { 0 }
}

fn js_text(value: &wasm_bindgen::JsValue) -> String {
    value.as_string().unwrap_or_else(|| format!("{value:?}"))
}

impl WebConnection {
    /// Starts connecting to `url` (`ws://` or `wss://`); the socket opens later, on the event
    /// loop. `waker` runs after each open, message, close and error.
    pub fn open(url: &str, waker: Waker) -> Result<Self, ConnError> {
        if !(url.starts_with("ws://") || url.starts_with("wss://")) {
            return Err(ConnError::BadUrl(url.to_owned()));
        }
        let socket = WebSocket::new(url).map_err(|e| ConnError::WebSocket(js_text(&e)))?;
        socket.set_binary_type(BinaryType::Arraybuffer);
        let inbox = Rc::new(RefCell::new(Inbox::default()));

        // The header goes out before the state says Open, so it precedes every message.
        let (i, w, s) = (Rc::clone(&inbox), Rc::clone(&waker), socket.clone());
        let on_open = Closure::<dyn FnMut(Event)>::new(move |_: Event| {
            let header = stream_header::header();
            let mut inbox = i.borrow_mut();
            match s.send_with_u8_array(&header) {
                Ok(()) => {
                    inbox.header_bytes_out =
                        header.len() as u64 + ws_frame_header_bytes(header.len(), true);
                    inbox.state = LinkState::Open;
                }
                Err(e) => inbox
                    .messages
                    .push_back(Err(ConnError::WebSocket(js_text(&e)))),
            }
            drop(inbox);
            w();
        });
        let (i, w, s) = (Rc::clone(&inbox), Rc::clone(&waker), socket.clone());
        let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |event: MessageEvent| {
            let data = event.data();
            let mut inbox = i.borrow_mut();
            let msg = match data.dyn_into::<ArrayBuffer>() {
                Ok(buffer) => {
                    let bytes = Uint8Array::new(&buffer).to_vec();
                    inbox.bytes_in +=
                        bytes.len() as u64 + ws_frame_header_bytes(bytes.len(), false);
                    if inbox.header_seen {
                        inbox.messages_in += 1;
                        Some(decode_server(&bytes).map_err(ConnError::from))
                    } else {
                        match stream_header::check(&bytes) {
                            Ok(_) => {
                                inbox.header_seen = true;
                                None
                            }
                            // Nothing after a header this build cannot read is decodable.
                            Err(e) => {
                                let _ = s.close();
                                Some(Err(ConnError::Header(e)))
                            }
                        }
                    }
                }
                Err(_) => Some(Err(ConnError::TextMessage)),
            };
            if let Some(msg) = msg {
                inbox.messages.push_back(msg);
            }
            drop(inbox);
            w();
        });
        let (i, w) = (Rc::clone(&inbox), Rc::clone(&waker));
        let on_close = Closure::<dyn FnMut(CloseEvent)>::new(move |event: CloseEvent| {
            i.borrow_mut().state = LinkState::Closed {
                code: event.code(),
                reason: event.reason(),
            };
            w();
        });
        // An error event is always followed by a close event; the close carries the state.
        let w = Rc::clone(&waker);
        let on_error = Closure::<dyn FnMut(Event)>::new(move |_: Event| w());

        socket.set_onopen(Some(on_open.as_ref().unchecked_ref()));
        socket.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        socket.set_onclose(Some(on_close.as_ref().unchecked_ref()));
        socket.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        Ok(WebConnection {
            socket,
            inbox,
            url: url.to_owned(),
            bytes_out: 0,
            _on_open: on_open,
            _on_message: on_message,
            _on_close: on_close,
            _on_error: on_error,
        })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    pub fn state(&self) -> LinkState {
        self.inbox.borrow().state.clone()
    }

    /// Sends one message; only once the socket is open.
    pub fn send(&mut self, msg: &ClientMsg) -> Result<(), ConnError> {
        match self.state() {
            LinkState::Open => {}
            LinkState::Connecting => return Err(ConnError::NotOpen),
            LinkState::Closed { .. } => return Err(ConnError::Closed),
        }
        let payload = encode_client(msg)?;
        self.socket
            .send_with_u8_array(&payload)
            .map_err(|e| ConnError::WebSocket(js_text(&e)))?;
        self.bytes_out += payload.len() as u64 + ws_frame_header_bytes(payload.len(), true);
        Ok(())
    }

    /// The next message received, if any (never waits).
    pub fn try_recv(&mut self) -> Option<Result<ServerMsg, ConnError>> {
        self.inbox.borrow_mut().messages.pop_front()
    }

    /// Bytes received: payloads plus frame headers.
    pub fn bytes_in(&self) -> u64 {
        self.inbox.borrow().bytes_in
    }

    /// Bytes sent: payloads plus (masked) frame headers.
    pub fn bytes_out(&self) -> u64 {
        self.bytes_out + self.inbox.borrow().header_bytes_out
    }

    pub fn messages_in(&self) -> u64 {
        self.inbox.borrow().messages_in
    }

    /// Starts an orderly close (best effort; Bye is the caller's to send).
    pub fn close(&self) {
        let _ = self.socket.close();
    }
}

impl Drop for WebConnection {
    fn drop(&mut self) {
        // The closures die with `self`; the socket must not call them afterwards.
        self.socket.set_onopen(None);
        self.socket.set_onmessage(None);
        self.socket.set_onclose(None);
        self.socket.set_onerror(None);
        let _ = self.socket.close();
    }
}
