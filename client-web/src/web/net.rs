//! The stream, pumped as soon as the socket has news: every WebSocket event ticks the
//! [`LiveStream`] right away (so the handshake, Resume and Updates never wait for a frame to be
//! drawn) and then asks egui for a frame; each frame ticks it too, for timed work (retries).
//! The browser runs socket events between tasks, never inside a frame, so the stream's
//! `RefCell` is never contended; a tick that finds it borrowed is skipped, not a panic.

use std::cell::{Ref, RefCell, RefMut};
use std::rc::Rc;

use cas_client::connection::WebConnection;

use super::dom;
use cas_client::live::LiveStream;

pub struct Net {
    stream: RefCell<LiveStream<WebConnection>>,
    ctx: egui::Context,
}

impl Net {
    pub fn new(url: &str, model: Option<String>, ctx: egui::Context) -> Rc<Self> {
        Rc::new(Net {
            stream: RefCell::new(LiveStream::new(url, model, "cas-web")),
            ctx,
        })
    }

    /// Ticks the stream now. Socket events tick it through the waker given to each
    /// connection, which also schedules a frame to show what arrived.
    pub fn pump(self: &Rc<Self>) {
        let weak = Rc::downgrade(self);
        let waker: Rc<dyn Fn()> = Rc::new(move || {
            if let Some(net) = weak.upgrade() {
                net.pump();
                net.ctx.request_repaint();
            }
        });
        if let Ok(mut stream) = self.stream.try_borrow_mut() {
            stream.tick(dom::now_ms(), &mut |url| {
                WebConnection::open(url, Rc::clone(&waker)).map_err(|e| e.to_string())
            });
        }
    }

    pub fn stream(&self) -> Ref<'_, LiveStream<WebConnection>> {
        self.stream.borrow()
    }

    /// For one statement at a time: a second borrow while this one lives would panic.
    pub fn stream_mut(&self) -> RefMut<'_, LiveStream<WebConnection>> {
        self.stream.borrow_mut()
    }
}
