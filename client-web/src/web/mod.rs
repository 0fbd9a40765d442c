//! The browser side: the wasm entry point starts eframe's web runner on the page's canvas
//! with the viewer app, or says on the page why it cannot (a bad URL parameter, a browser
//! with neither WebGPU nor WebGL2).

mod app;
mod dom;
mod dp_painter;
mod net;
mod painter;
mod panels;

use std::cell::RefCell;

use wasm_bindgen::prelude::wasm_bindgen;

use crate::params::PageParams;

thread_local! {
    static RUNNER: RefCell<Option<eframe::WebRunner>> = const { RefCell::new(None) };
}

#[wasm_bindgen(start)]
pub fn start() {
    let _ = eframe::WebLogger::init(log::LevelFilter::Warn);
    let (search, protocol, host) = dom::location();
    let params = match PageParams::parse(&search) {
        Ok(p) => p,
        Err(e) => return dom::show_message(&format!("Bad URL parameter: {e}")),
    };
    let url = params.ws_url(&protocol, &host);
    let token = crate::params::token_from_fragment(&dom::fragment());
    let Some(canvas) = dom::canvas("cas-canvas") else {
        return dom::show_message("The page has no canvas with id cas-canvas.");
    };
    dom::set_status("starting", "starting…");
    wasm_bindgen_futures::spawn_local(async move {
        let runner = eframe::WebRunner::new();
        let started = runner
            .start(
                canvas,
                eframe::WebOptions::default(),
                Box::new(move |cc| Ok(Box::new(app::WebApp::new(cc, params, url, token)))),
            )
            .await;
        match started {
            Ok(()) => RUNNER.with(|r| *r.borrow_mut() = Some(runner)),
            Err(e) => {
                dom::set_status("no-graphics", "no graphics");
                dom::show_message(&format!(
                    "This viewer draws with WebGPU or WebGL2, and this browser offers neither \
                     (or they are turned off): {}",
                    dom::js_text(&e)
                ));
            }
        }
    });
}
