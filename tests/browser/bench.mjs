// Page load → first image and → converged view, in a fresh headless Chromium per run (no
// cache), read from the page's own RESULT line (milliseconds since navigation start).
// Prints one line per run and a median per URL as a Markdown table row.
//
//   node bench.mjs --runs 5 [--gpu webgpu|webgl] [--chromium PATH] URL...

import { launch } from './chromium.mjs';

const argv = process.argv.slice(2);
const opt = { runs: 5, gpu: 'webgpu', chromium: '/usr/bin/chromium', urls: [] };
for (let i = 0; i < argv.length; i++) {
  if (argv[i] === '--runs') opt.runs = Number(argv[++i]);
  else if (argv[i] === '--gpu') opt.gpu = argv[++i];
  else if (argv[i] === '--chromium') opt.chromium = argv[++i];
  else opt.urls.push(argv[i]);
}
const median = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };

async function once(url) {
  const browser = await launch(opt.chromium, opt.gpu);
  try {
    const page = browser.context.pages()[0] ?? await browser.context.newPage();
    const result = new Promise((resolve, reject) => {
      page.on('console', (m) => {
        if (m.text().startsWith('RESULT: ')) resolve(JSON.parse(m.text().slice(8)));
      });
      setTimeout(() => reject(new Error(`no RESULT from ${url}`)), 300_000);
    });
    await page.goto(url);
    return await result;
  } finally {
    await browser.close();
  }
}

for (const url of opt.urls) {
  const runs = [];
  for (let i = 0; i < opt.runs; i++) {
    const r = await once(url);
    runs.push(r);
    console.log(`run ${i + 1}: ${r.backend}/${r.generation} first image ${r.first_image_ms.toFixed(0)} ms, `
      + `converged ${r.converged_ms.toFixed(0)} ms, graphics up ${r.app_ready_ms.toFixed(0)} ms, `
      + `first update ${r.first_update_ms.toFixed(0)} ms, cut ${r.nodes_in_cut}, ${r.bytes_received} B`);
  }
  const m = (k) => median(runs.map((r) => r[k])).toFixed(0);
  const r = runs[0];
  console.log(`| ${url} | ${r.backend} / ${r.generation} | ${m('first_image_ms')} | ${m('converged_ms')} `
    + `| ${m('app_ready_ms')} | ${r.nodes_in_cut} | ${r.bytes_received} |`);
}
