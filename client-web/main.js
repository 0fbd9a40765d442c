// Starts the viewer (in its own file, so the page runs under a CSP without inline scripts).
const message = document.getElementById('cas-message');
const fail = (text) => { message.hidden = false; message.textContent = text; };
if (typeof WebAssembly !== 'object') {
  fail('This viewer needs WebAssembly, which this browser does not offer.');
} else {
  try {
    const wasm = await import('./cas_web.js');
    await wasm.default();
    // For scripts and tests: the page's stats (backend, cut, bytes, timings) as an object.
    window.casStats = () => JSON.parse(wasm.cas_stats());
  } catch (e) {
    fail('The viewer could not start: ' + e);
  }
}
