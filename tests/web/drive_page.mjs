// Drives the web page in headless Chromium (Debian's) with playwright-core: a refused upload shown in words,
// then the bundled sample by keyboard, submit, follow the stages, the rendered result.
// Usage: node tests/web/drive_page.mjs URL API_KEY OUT_DIR   (prints one JSON line of findings)
import { mkdtempSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { chromium } from "playwright-core";

const [url, apiKey, outDir] = process.argv.slice(2);
const profile = mkdtempSync(join(tmpdir(), "tmt-chromium-"));
const context = await chromium.launchPersistentContext(profile, {
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run",
    // WebGL on the CPU for <model-viewer>: SwiftShader must be asked for explicitly in current Chromium.
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
  ],
  viewport: { width: 1200, height: 1600 },
  acceptDownloads: true,
});
const found = { consoleErrors: [], stateSeen: [] };
try {
  const page = context.pages()[0] || (await context.newPage());
  page.on("console", (m) => { if (m.type() === "error") found.consoleErrors.push(m.text()); });
  page.on("pageerror", (e) => found.consoleErrors.push(String(e)));
  const external = [];
  page.on("request", (r) => { if (!r.url().startsWith(url) && !r.url().startsWith("blob:") && !r.url().startsWith("data:")) external.push(r.url()); });
  await page.goto(url);
  found.title = await page.title();
  found.modelViewerDefined = await page.evaluate(async () => {
    await customElements.whenDefined("model-viewer");
    // Full resolution all along: model-viewer otherwise lowers it while frames are slow (the CPU renders
    // them here), so pictures taken at different times would differ in detail, not only in material.
    customElements.get("model-viewer").minimumRenderScale = 1;
    return true;
  });

  // Errors in words: no key, then a text file as the photo.
  await page.click("#submit");
  found.noKeyError = await page.textContent("#error");
  await page.fill("#api-key", apiKey);
  await page.setInputFiles("#photo", { name: "notes.txt", mimeType: "text/plain", buffer: Buffer.from("hello") });
  await page.setInputFiles("#shape", { name: "notes.glb", mimeType: "model/gltf-binary", buffer: Buffer.from("glTF....") });
  await page.click("#submit");
  await page.waitForSelector("body[data-state=failed]");
  found.badUploadError = await page.textContent("#error");

  // Previews at 512 px (preview_size), then the keyboard path: focus "use the bundled sample", Enter; focus
  // moves to submit; Enter.
  await page.selectOption("#preview-size", "512");
  await page.selectOption("#up-axis", "y");
  await page.focus("#use-sample");
  await page.keyboard.press("Enter");
  await page.waitForFunction(() => document.activeElement && document.activeElement.id === "submit");
  await page.keyboard.press("Enter");
  await page.waitForSelector("body[data-state=running]", { timeout: 30000 });
  // Record the stages as the page shows them.
  const stages = new Set();
  while (true) {
    const state = await page.evaluate(() => document.body.dataset.state);
    const text = await page.textContent("#status-text");
    stages.add(text.replace(/^Job \w+: /, ""));
    if (state !== "running") break;
    await page.waitForTimeout(100);
  }
  found.statusTexts = [...stages];
  found.finalState = await page.evaluate(() => document.body.dataset.state);
  found.error = await page.textContent("#error");
  await page.waitForSelector("body[data-viewer=loaded]", { timeout: 60000 });
  // Let model-viewer draw a few frames, then take the viewer's picture.
  await page.evaluate(() => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(() => setTimeout(ok, 500)))));
  found.viewer = await page.evaluate(() => {
    const v = document.getElementById("viewer");
    return { loaded: v.loaded, modelVisible: v.modelIsVisible, src: v.src.slice(0, 5) };
  });
  await page.locator("#viewer").screenshot({ path: join(outDir, "viewer.png") });
  found.partRows = await page.locator("#parts tbody tr").count();
  found.firstPart = await page.locator("#parts tbody tr").first().innerText();
  found.colourErrors = await page.locator("#parts tbody tr td:nth-child(5)").allInnerTexts();
  found.previews = await page.evaluate(() => [...document.querySelectorAll("#previews img")].map((i) => ({ alt: i.alt, w: i.naturalWidth, h: i.naturalHeight })));

  // Swatches: every chosen and alternative material's image has loaded.
  found.swatches = await page.evaluate(() => Promise.all([...document.querySelectorAll("#parts img.swatch")].map((i) =>
    (i.complete ? Promise.resolve() : new Promise((ok) => { i.onload = i.onerror = ok; })).then(() => ({ src: i.getAttribute("src"), w: i.naturalWidth })))));
  found.choices = await page.evaluate(() => [...document.querySelectorAll("#parts tbody tr")].map((tr) => ({
    part: tr.dataset.part,
    names: [...tr.querySelectorAll("button.material span")].map((s) => s.textContent),
    pressed: [...tr.querySelectorAll("button.material")].map((b) => b.getAttribute("aria-pressed")),
  })));
  // What the viewer really draws: each primitive's active material, read from model-viewer's scene graph
  // (its primitive list is private: found by its symbol's description, for this check only).
  const readBack = () => page.evaluate(() => {
    const model = document.getElementById("viewer").model;
    const key = Object.getOwnPropertySymbols(model).find((s) => s.description === "primitives");
    if (!key) return { error: "no primitive list in this model-viewer" };
    return Object.fromEntries(model[key].map((p) => [p.mesh.name, p.getActiveMaterial().name]));
  });
  // The camera settles at once (no framing animation left over from a resize), then a few frames are drawn.
  const frames = () => page.evaluate(() => new Promise((ok) => {
    document.getElementById("viewer").jumpCameraToGoal();
    requestAnimationFrame(() => requestAnimationFrame(() => setTimeout(ok, 300)));
  }));
  const pick = async (part, k) => {
    const button = page.locator(`#parts tr[data-part="${part}"] button.material`).nth(k);
    await button.click();
    await page.waitForFunction((el) => el.getAttribute("aria-pressed") === "true", await button.elementHandle());
    await frames();
  };
  // Pictures before, after one switch and after going back, without the viewer's "drag me" hand in them.
  await page.evaluate(() => document.getElementById("viewer").setAttribute("interaction-prompt", "none"));
  await frames();
  await page.locator("#viewer").screenshot({ path: join(outDir, "viewer-before.png") });
  found.materials = { before: await readBack() };
  found.variants = await page.evaluate(() => document.getElementById("viewer").availableVariants);
  await pick("seat_surface", 1);
  found.materials.seat = await readBack();
  await page.locator("#viewer").screenshot({ path: join(outDir, "viewer-seat.png") });
  await pick("back_surface", 1);
  found.materials.back = await readBack();
  // The download now has both choices as its default materials: saved as a user's click saves it.
  await page.waitForSelector('#download-glb[data-ready="2"]');
  const [download] = await Promise.all([page.waitForEvent("download"), page.click("#download-glb")]);
  await download.saveAs(join(outDir, "chosen.glb"));
  found.downloadName = download.suggestedFilename();
  // All parts at once: back to the best materials.
  await page.selectOption("#variant", "best");
  await page.waitForFunction(() => document.body.dataset.switched === "3");
  await frames();
  found.materials.best = await readBack();
  found.pressedAfterBest = await page.evaluate(() => [...document.querySelectorAll("#parts button.material[aria-pressed=true]")].map((b) => b.closest("tr").dataset.part + ":" + b.querySelector("span").textContent));
  await page.locator("#viewer").screenshot({ path: join(outDir, "viewer-best.png") });
  found.downloadHref = await page.getAttribute("#download-glb", "href");
  found.upSource = await page.evaluate(async () => (await (await fetch(document.getElementById("download-report").href)).json()).up_source);
  found.external = external;
  await page.screenshot({ path: join(outDir, "page.png"), fullPage: true });
} catch (err) {
  found.exception = String(err && err.stack || err);
} finally {
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
console.log(JSON.stringify(found));
