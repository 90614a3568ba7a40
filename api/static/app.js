// The TMT web page: choose or drop a photo and a GLB, submit, follow the job's events, show the result.
// Requests carry the API key in an Authorization header, so downloads go through fetch() and blob URLs.

const $ = (id) => document.getElementById(id);
const STAGES = ["load", "segment", "pose", "projection", "translation", "predict", "assign", "export", "previews"];
const chosen = { photo: null, shape: null };
let blobUrls = [];

function setState(state) { document.body.dataset.state = state; }
function key() { return $("api-key").value.trim(); }
function auth() { return { Authorization: `Bearer ${key()}` }; }

function showError(text) {
  const el = $("error");
  el.textContent = text;
  el.hidden = !text;
}

async function errorText(response) {
  try {
    const body = await response.json();
    if (body.error) return `${body.error.message} (${body.error.code})`;
  } catch (_) { /* not JSON */ }
  return `the server answered HTTP ${response.status}`;
}

function choose(kind, file) {
  chosen[kind] = file;
  if (kind === "photo") {
    const img = $("photo-preview");
    img.src = URL.createObjectURL(file);
    img.hidden = false;
  } else {
    $("shape-name").textContent = file.name || "shape.glb";
  }
}

for (const kind of ["photo", "shape"]) {
  $(kind).addEventListener("change", (e) => { if (e.target.files[0]) choose(kind, e.target.files[0]); });
  const zone = $(`${kind}-drop`);
  zone.addEventListener("dragover", (e) => { e.preventDefault(); zone.classList.add("over"); });
  zone.addEventListener("dragleave", () => zone.classList.remove("over"));
  zone.addEventListener("drop", (e) => {
    e.preventDefault();
    zone.classList.remove("over");
    if (e.dataTransfer.files[0]) choose(kind, e.dataTransfer.files[0]);
  });
}

$("api-key").value = localStorage.getItem("tmt-api-key") || "";
$("api-key").addEventListener("change", () => localStorage.setItem("tmt-api-key", key()));

$("use-sample").addEventListener("click", async () => {
  showError("");
  try {
    const [photo, shape] = await Promise.all(["exemplar.jpg", "chair.glb"].map(async (name) => {
      const r = await fetch(`/samples/${name}`);
      if (!r.ok) throw new Error(`could not load the sample ${name} (HTTP ${r.status})`);
      return new File([await r.blob()], name, { type: r.headers.get("content-type") });
    }));
    choose("photo", photo);
    choose("shape", shape);
    $("photo").value = "";  // the file pickers no longer name what will be sent
    $("shape").value = "";
    $("submit").focus();
  } catch (err) { showError(err.message); }
});

function renderStages(job) {
  const done = STAGES.indexOf(job.progress.stage);
  $("stages").replaceChildren(...STAGES.map((stage, i) => {
    const li = document.createElement("li");
    li.textContent = stage + (i <= done ? " \u2713" : "");
    if (i <= done) li.className = "done";
    return li;
  }));
  $("progress").value = job.progress.fraction;
  $("status-text").textContent = `Job ${job.id}: ${job.status}` + (job.progress.stage ? `, ${job.progress.stage} done` : "");
}

async function followEvents(id, onJob) {
  // Server-sent events read through fetch (EventSource cannot send an Authorization header).
  const r = await fetch(`/transfer/${id}/events`, { headers: auth() });
  if (!r.ok || !r.body) throw new Error(await errorText(r));
  const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += value;
    let cut;
    while ((cut = buffer.indexOf("\n\n")) >= 0) {
      const block = buffer.slice(0, cut);
      buffer = buffer.slice(cut + 2);
      const data = block.split("\n").filter((l) => l.startsWith("data: ")).map((l) => l.slice(6)).join("\n");
      if (data && block.includes("event: status")) {
        const job = JSON.parse(data);
        onJob(job);
        if (["succeeded", "failed", "canceled"].includes(job.status)) return job;
      }
    }
  }
}

async function poll(id, onJob) {
  for (;;) {
    const r = await fetch(`/transfer/${id}`, { headers: auth() });
    if (!r.ok) throw new Error(await errorText(r));
    const job = await r.json();
    onJob(job);
    if (["succeeded", "failed", "canceled"].includes(job.status)) return job;
    await new Promise((ok) => setTimeout(ok, 700));
  }
}

async function blobOf(path) {
  const r = await fetch(path, { headers: auth() });
  if (!r.ok) throw new Error(await errorText(r));
  const url = URL.createObjectURL(await r.blob());
  blobUrls.push(url);
  return url;
}

function figure(src, caption) {
  const fig = document.createElement("figure");
  const img = document.createElement("img");
  img.src = src;
  img.alt = caption;
  const cap = document.createElement("figcaption");
  cap.textContent = caption;
  fig.append(img, cap);
  return fig;
}

// Switching materials. The result GLB has a KHR_materials_variants variant per rank ("best", "alternative 1",
// ...: every part at once) and one per part and material ("<part>: <material name>", mapped on that part only,
// export/textured.py). <model-viewer> leaves the parts a variant does not map as they are, so selecting one part's
// variant after another keeps both choices. model-viewer 4.x has no public call that sets one primitive's
// material, which is why the choices are variants in the file.
const choice = { parts: [], queue: Promise.resolve(), result: null, original: null, download: Promise.resolve() };

// The download carries the choices as the file's default materials, for tools that ignore variants: the
// server applies each changed part's variant (GET result.glb?variant=...). Refreshed after every change.
function refreshDownload() {
  const picks = choice.parts.filter((p) => p.current !== 0).map((p) => `${p.name}: ${p.ranked[p.current].material_name}`);
  const link = $("download-glb");
  link.dataset.choices = String(picks.length);
  choice.download = choice.download.then(async () => {
    if (!picks.length) { link.href = choice.original; return; }
    const query = new URLSearchParams(picks.map((v) => ["variant", v]));
    try { link.href = await blobOf(`${choice.result}?${query}`); } catch (err) { showError(err.message); }
  }).then(() => { link.dataset.ready = link.dataset.choices; });
  return choice.download;
}

function viewerReady() {
  const viewer = $("viewer");
  if (viewer.loaded) return Promise.resolve();
  return new Promise((ok) => viewer.addEventListener("load", ok, { once: true }));
}

function applyVariant(name) {
  // One switch at a time: model-viewer applies only the last of several changes made before it updates.
  choice.queue = choice.queue.then(viewerReady).then(() => new Promise((done) => {
    const viewer = $("viewer");
    if (viewer.variantName === name) { done(); return; }
    const timer = setTimeout(done, 15000);
    viewer.addEventListener("variant-applied", () => { clearTimeout(timer); done(); }, { once: true });
    viewer.variantName = name;
  }));
  return choice.queue;
}

function markChosen(part) {
  part.buttons.forEach((b, k) => b.setAttribute("aria-pressed", String(k === part.current)));
}

async function chooseMaterial(part, k) {
  if (part.current === k) return;
  const name = `${part.name}: ${part.ranked[k].material_name}`;
  await viewerReady();
  if (!$("viewer").availableVariants.includes(name)) { showError(`the result has no variant ${name}`); return; }
  part.current = k;
  await applyVariant(name);
  markChosen(part);
  await refreshDownload();
  document.body.dataset.switched = String(Number(document.body.dataset.switched || 0) + 1);
}

async function chooseRank(k) {
  await applyVariant($("variant").options[k].value);
  for (const part of choice.parts) {
    if (k < part.ranked.length) part.current = k; // a part ranked fewer materials keeps its choice
    markChosen(part);
  }
  await refreshDownload();
  document.body.dataset.switched = String(Number(document.body.dataset.switched || 0) + 1);
}

function materialButton(m, rank) {
  const button = document.createElement("button");
  button.type = "button";
  button.className = "material";
  const img = document.createElement("img");
  img.className = "swatch";
  // public: no key, cached by the browser; in the result's colour when the colour match tinted it
  img.src = `/materials/${m.material_id}/swatch.png` + (m.tint ? `?tint=${m.tint.join(",")}` : "");
  img.alt = "";
  img.width = img.height = 48;
  const name = document.createElement("span");
  name.textContent = m.material_name ?? `material ${m.material_id}`;  // reports before material_name in alternatives
  const detail = document.createElement("small");
  detail.textContent = rank === 0 ? `${m.category}, chosen` : `${m.category}, score ${m.score.toFixed(3)}`;
  button.append(img, name, detail);
  button.dataset.materialId = m.material_id;
  return button;
}

function partRow(p) {
  const tr = document.createElement("tr");
  tr.dataset.part = p.name;
  const chosen = { material_id: p.material_id, material_name: p.material_name, category: p.category, tint: p.tint };
  const part = { name: p.name, current: 0, ranked: [chosen, ...p.alternatives] };
  part.buttons = part.ranked.map((m, k) => {
    const button = materialButton(m, k);
    button.addEventListener("click", () => chooseMaterial(part, k));
    return button;
  });
  markChosen(part);
  choice.parts.push(part);
  const group = document.createElement("div");
  group.className = "materials";
  group.setAttribute("role", "group");
  group.setAttribute("aria-label", `material of ${p.name}`);
  group.append(...part.buttons);
  const colour = p.colour_error == null ? "not in view" : p.colour_error.toFixed(1);
  // How the label was found: the file's extras or names, or the part labeller's guess from the geometry.
  const found = p.label_source === "geometry" ? `from geometry, ${(100 * p.label_confidence).toFixed(0)} % sure`
    : p.label_source === "none" ? "not found" : `from the file's ${p.label_source}`;
  const label = document.createElement("span");
  label.append(p.label.split("/").slice(-1)[0]);
  const how = document.createElement("small");
  how.className = "label-source";
  how.append(` (${found})`);
  label.title = p.label;
  label.append(how);
  for (const cell of [p.name, label, group, p.confidence.toFixed(3), colour]) {
    const td = document.createElement("td");
    td.append(cell);
    tr.append(td);
  }
  return tr;
}

async function showResult(job) {
  const viewer = $("viewer");
  viewer.addEventListener("load", () => { document.body.dataset.viewer = "loaded"; }, { once: true });
  viewer.addEventListener("error", (e) => showError(`the 3D viewer could not show the result: ${e.detail?.type || "error"}`), { once: true });
  viewer.variantName = null;
  const glb = await blobOf(job.links.result);
  viewer.src = glb;
  $("download-glb").href = glb;
  choice.result = job.links.result;
  choice.original = glb;
  const reportUrl = await blobOf(job.links.report);
  $("download-report").href = reportUrl;
  const report = await (await fetch(reportUrl)).json();
  choice.parts = [];
  $("parts").tBodies[0].replaceChildren(...report.parts.map(partRow));
  const ranks = Math.max(...choice.parts.map((p) => p.ranked.length));
  $("variant").replaceChildren(...Array.from({ length: ranks }, (_, k) => new Option(k === 0 ? "best" : `alternative ${k}`)));
  const figures = [figure($("photo-preview").src, "your photo")];
  for (const [name, link] of Object.entries(job.links.previews)) figures.push(figure(await blobOf(link), name.replaceAll("_", " ")));
  $("previews").replaceChildren(...figures);
  $("result").hidden = false;
  setState("done");
}

$("submit-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  showError("");
  if (!key()) { showError("Enter your API key."); $("api-key").focus(); return; }
  if (!chosen.photo || !chosen.shape) { showError("Choose a photo and a shape first, or use the bundled sample."); return; }
  blobUrls.forEach((u) => URL.revokeObjectURL(u));
  blobUrls = [];
  $("result").hidden = true;
  delete document.body.dataset.viewer;
  const form = new FormData();
  form.append("photo", chosen.photo, chosen.photo.name || "photo");
  form.append("shape", chosen.shape, chosen.shape.name || "shape.glb");
  const category = $("category").value;
  const options = { preview_size: Number($("preview-size").value), up_axis: $("up-axis").value };
  if (category) options.category = category;
  form.append("options", JSON.stringify(options));
  $("submit").disabled = true;
  setState("submitting");
  try {
    const r = await fetch("/transfer", { method: "POST", headers: auth(), body: form });
    if (r.status !== 202) throw new Error(await errorText(r));
    let job = await r.json();
    setState("running");
    renderStages(job);
    try {
      job = (await followEvents(job.id, renderStages)) || (await poll(job.id, renderStages));
    } catch (_) {
      job = await poll(job.id, renderStages); // a proxy that buffers streams: fall back to polling
    }
    if (job.status === "succeeded") {
      await showResult(job);
    } else {
      setState("failed");
      showError(job.error ? `The job failed: ${job.error.message} (${job.error.code})` : `The job was ${job.status}.`);
    }
  } catch (err) {
    setState("failed");
    showError(err.message);
  } finally {
    $("submit").disabled = false;
  }
});

$("variant").addEventListener("change", (e) => chooseRank(e.target.selectedIndex));

setState("idle");
