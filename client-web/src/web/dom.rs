//! The few things the page needs from the document outside the canvas: the clock, the URL,
//! the status line and error message elements of `index.html`, console lines, and the stats
//! JSON that `window.casStats()` returns to scripts.

use std::cell::RefCell;

use wasm_bindgen::prelude::wasm_bindgen;

thread_local! {
    static STATS_JSON: RefCell<String> = RefCell::new("{}".into());
}

/// Milliseconds since navigation start.
pub fn now_ms() -> f64 {
    web_sys::window()
        .and_then(|w| w.performance())
        .map_or(0.0, |p| p.now())
}

/// `location.search`, `location.protocol`, `location.host`.
pub fn location() -> (String, String, String) {
    let Some(loc) = web_sys::window().map(|w| w.location()) else {
        return Default::default();
    };
    (
        loc.search().unwrap_or_default(),
        loc.protocol().unwrap_or_default(),
        loc.host().unwrap_or_default(),
    )
}

/// `location.hash` (with its `#`), where the page's access token is.
pub fn fragment() -> String {
    web_sys::window()
        .and_then(|w| w.location().hash().ok())
        .unwrap_or_default()
}

/// Asks for an access token; with one, puts it in the fragment and loads the page again (a
/// fragment change alone does not reload). Returns whether it reloads.
pub fn ask_token_and_reload(why: &str) -> bool {
    let Some(window) = web_sys::window() else {
        return false;
    };
    let asked = window.prompt_with_message(&format!("{why}\n\nAccess token:"));
    let Some(token) = asked.ok().flatten().filter(|t| !t.trim().is_empty()) else {
        return false;
    };
    let location = window.location();
    let encoded: String = token
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
        .collect();
    location.set_hash(&format!("token={encoded}")).is_ok() && location.reload().is_ok()
}

fn element(id: &str) -> Option<web_sys::Element> {
    web_sys::window()?.document()?.get_element_by_id(id)
}

pub fn canvas(id: &str) -> Option<web_sys::HtmlCanvasElement> {
    use wasm_bindgen::JsCast;
    element(id)?.dyn_into().ok()
}

/// The status line: `status` in its `data-status` attribute (for scripts), `text` shown.
pub fn set_status(status: &str, text: &str) {
    if let Some(e) = element("cas-status") {
        let _ = e.set_attribute("data-status", status);
        e.set_text_content(Some(text));
    }
}

/// A message over the page for what stops the viewer (no graphics, a bad URL).
pub fn show_message(text: &str) {
    if let Some(e) = element("cas-message") {
        let _ = e.remove_attribute("hidden");
        e.set_text_content(Some(text));
    }
    web_sys::console::warn_1(&text.into());
}

pub fn console_warn(line: &str) {
    web_sys::console::warn_1(&line.into());
}

pub fn console_log(line: &str) {
    web_sys::console::log_1(&line.into());
}

pub fn set_stats_json(json: String) {
    STATS_JSON.with(|s| *s.borrow_mut() = json);
}

/// The page's current report as JSON (`window.casStats()` in index.html parses it).
#[wasm_bindgen]
pub fn cas_stats() -> String {
    STATS_JSON.with(|s| s.borrow().clone())
}

pub fn js_text(value: &wasm_bindgen::JsValue) -> String {
    value.as_string().unwrap_or_else(|| format!("{value:?}"))
}
