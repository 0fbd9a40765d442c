// The system Chromium, headless, with the flags of GUIDE §3 (WebGPU on a canvas works only
// with exactly these) or, for `webgl`, without the WebGPU ones (the page then gets WebGL2
// through ANGLE's SwiftShader), or, for `none`, with no 3-D API at all. A fresh profile
// directory per launch: no cache, no state.

import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

export const BASE_FLAGS = ['--headless', '--no-sandbox', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync'];
export const WEBGPU_FLAGS = ['--enable-unsafe-webgpu', '--enable-features=Vulkan',
  '--use-vulkan=swiftshader', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'];
export const WEBGL_FLAGS = ['--use-angle=swiftshader', '--enable-unsafe-swiftshader'];
// `none`: a browser without any 3-D API, for the page's no-graphics message.
export const NO_GRAPHICS_FLAGS = ['--disable-3d-apis'];

// Playwright refuses --user-data-dir in `args`; a persistent context passes the same flag.
export async function launch(executablePath, gpu) {
  const userDataDir = mkdtempSync(join(tmpdir(), 'cas-chromium-'));
  const extra = { webgpu: WEBGPU_FLAGS, webgl: WEBGL_FLAGS, none: NO_GRAPHICS_FLAGS }[gpu];
  if (!extra) throw new Error(`unknown --gpu ${gpu} (webgpu, webgl or none)`);
  const args = [...BASE_FLAGS, ...extra];
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath, headless: true, args,
    viewport: { width: 1280, height: 800 }, deviceScaleFactor: 1,
  });
  const close = async () => {
    await context.close().catch(() => {});
    rmSync(userDataDir, { recursive: true, force: true });
  };
  return { context, close };
}
