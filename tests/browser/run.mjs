// Drives the web client in the system's headless Chromium through playwright-core (never a
// downloaded browser). Opens the page, collects its console, waits for the page's `RESULT:`
// lines, screenshots the view and prints one `DRIVER: {json}` summary on stdout. Scenario
// `reconnect` also prints `EVENT: ...` lines so the caller (the cargo test) can kill and restart
// the server at the right moments: `EVENT: converged` → kill it; the page then shows
// "reconnecting" → `EVENT: reconnecting` → start it again; the page resumes → summary.
//
// Scenario `no-graphics` waits for the page's message instead of a RESULT.
//
//   node run.mjs --url URL [--gpu webgpu|webgl|none] [--scenario load|reconnect|no-graphics]
//                [--screenshot FILE] [--page-screenshot FILE] [--timeout-s N]
//                [--chromium PATH]
// --screenshot takes the view alone (for coverage), --page-screenshot the whole page.

import { launch } from './chromium.mjs';

function parseArgs(argv) {
  const args = { gpu: 'webgpu', scenario: 'load', timeoutS: 120, chromium: '/usr/bin/chromium' };
  for (let i = 0; i < argv.length; i += 2) {
    const [k, v] = [argv[i], argv[i + 1]];
    if (v === undefined) throw new Error(`${k} needs a value`);
    if (k === '--url') args.url = v;
    else if (k === '--gpu') args.gpu = v;
    else if (k === '--scenario') args.scenario = v;
    else if (k === '--screenshot') args.screenshot = v;
    else if (k === '--page-screenshot') args.pageScreenshot = v;
    else if (k === '--timeout-s') args.timeoutS = Number(v);
    else if (k === '--chromium') args.chromium = v;
    else throw new Error(`unknown option ${k}`);
  }
  if (!args.url) throw new Error('--url is required');
  return args;
}

const args = parseArgs(process.argv.slice(2));
const started = Date.now();
const deadline = started + args.timeoutS * 1000;
const summary = {
  url: args.url, gpu: args.gpu, scenario: args.scenario,
  results: [], steps: [], statuses: [], console_errors: [], page_errors: [], messages: [],
};
const emit = (name, obj) => console.log(`EVENT: ${name} ${JSON.stringify(obj ?? {})}`);

let resolveResult = null;
function nextResult(pred) {
  const found = summary.results.find(pred);
  if (found) return Promise.resolve(found);
  return new Promise((resolve, reject) => {
    resolveResult = (r) => { if (pred(r)) { resolveResult = null; resolve(r); } };
    setTimeout(() => reject(new Error('timed out waiting for a RESULT line')), deadline - Date.now());
  });
}

async function waitForStatus(page, pred, what) {
  while (Date.now() < deadline) {
    const s = await page.getAttribute('#cas-status', 'data-status');
    if (s && summary.statuses[summary.statuses.length - 1] !== s) summary.statuses.push(s);
    if (s && pred(s)) return s;
    await page.waitForTimeout(50);
  }
  throw new Error(`timed out waiting for status ${what}`);
}

class NoGraphics extends Error {}
let browser;
let exitCode = 0;
try {
  browser = await launch(args.chromium, args.gpu);
  const { context } = browser;
  const page = context.pages()[0] ?? await context.newPage();
  page.on('console', (msg) => {
    const text = msg.text();
    if (text.startsWith('RESULT: ')) {
      const r = JSON.parse(text.slice(8));
      summary.results.push(r);
      if (resolveResult) resolveResult(r);
    } else if (text.startsWith('STEP: ')) {
      summary.steps.push(JSON.parse(text.slice(6)));
    } else if (msg.type() === 'error') {
      summary.console_errors.push(text);
    } else {
      summary.messages.push(`${msg.type()}: ${text}`);
    }
  });
  page.on('pageerror', (e) => summary.page_errors.push(String(e)));

  await page.goto(args.url, { waitUntil: 'load' });
  if (args.scenario === 'no-graphics') {
    await page.waitForSelector('#cas-message:not([hidden])', { timeout: deadline - Date.now() });
    await waitForStatus(page, (s) => s === 'no-graphics', 'no-graphics');
    summary.message = await page.textContent('#cas-message');
    throw new NoGraphics();
  }
  const first = await nextResult(() => true);
  summary.first = first;
  if (args.scenario === 'reconnect') {
    emit('converged', { bytes_received: first.bytes_received, nodes_in_cut: first.nodes_in_cut });
    await waitForStatus(page, (s) => s.startsWith('reconnecting'), 'reconnecting');
    emit('reconnecting', {});
    const resumed = await nextResult((r) => r.resumes >= 1);
    summary.resumed = resumed;
    await waitForStatus(page, (s) => s === 'streaming', 'streaming');
  }
  if (args.screenshot) {
    // Let the frame that logged RESULT reach the canvas.
    await page.waitForTimeout(300);
    const last = summary.results[summary.results.length - 1];
    const [x, y, width, height] = last.view_rect_css;
    await page.screenshot({ path: args.screenshot, clip: { x, y, width, height } });
    summary.screenshot = args.screenshot;
  }
  if (args.pageScreenshot) await page.screenshot({ path: args.pageScreenshot });
  summary.stats = await page.evaluate(() => (window.casStats ? window.casStats() : null));
  summary.message = await page.evaluate(() => {
    const m = document.getElementById('cas-message');
    return m && !m.hidden ? m.textContent : null;
  });
} catch (e) {
  if (!(e instanceof NoGraphics)) {
    summary.failure = String(e && e.stack ? e.stack : e);
    exitCode = 1;
  }
} finally {
  summary.elapsed_ms = Date.now() - started;
  if (browser) await browser.close();
}
console.log(`DRIVER: ${JSON.stringify(summary)}`);
process.exit(exitCode);
