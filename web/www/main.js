// The page: reads the chosen files (or fetches the bundled sample), hands their bytes to the
// WebAssembly module (web/src/lib.rs), and shows what it returns. `?autorun=1` runs a frame on
// load (the sample, or `&rgb=URL&depth=URL&scale=S`) and leaves the outcome in
// `window.dcirnetTest` for `cargo xtask web-test`.
import init, { start } from "./pkg/dcirnet_web.js";

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const test = { state: "loading", message: "", width: 0, height: 0, depth_b64: "", frame_ms: 0 };
window.dcirnetTest = test;

function status(line) {
  $("status").textContent = line;
  test.message = line;
}

function fail(error) {
  // One sentence on the page, whatever went wrong.
  let text = error && error.message ? error.message : String(error);
  text = text.replace(/\s+/g, " ").trim();
  if (!/[.!?]$/.test(text)) text += ".";
  $("error").textContent = text;
  $("error").hidden = false;
  $("status").textContent = "";
  test.state = "error";
  test.message = text;
  setBusy(false);
}

let app = null;
let busy = false;
function setBusy(on) {
  busy = on;
  $("sample").disabled = on || !app;
  $("run").disabled = on || !app;
}

async function fetchBytes(url) {
  const response = await fetch(url);
  if (!response.ok) throw new Error(`could not fetch ${url}: HTTP ${response.status}`);
  return new Uint8Array(await response.arrayBuffer());
}

async function fileBytes(input) {
  const file = input.files[0];
  return file ? { bytes: new Uint8Array(await file.arrayBuffer()), name: file.name } : null;
}

const baseName = (url) => decodeURIComponent(url.split("?")[0].split("/").pop());

let defaultWeights = null;
async function loadWeights() {
  const chosen = await fileBytes($("weights"));
  if (chosen) {
    status(`reading the weights ${chosen.name}`);
    app.load_model(chosen.bytes, chosen.name);
    defaultWeights = null;
  } else if (!defaultWeights) {
    status("fetching the bundled model (12 MB)");
    defaultWeights = await fetchBytes("assets/dcirnet-tiny.safetensors");
    app.load_model(defaultWeights, "dcirnet-tiny.safetensors");
  }
}

function paint(canvas, rgba, width, height) {
  canvas.width = width;
  canvas.height = height;
  canvas.getContext("2d").putImageData(new ImageData(new Uint8ClampedArray(rgba), width, height), 0, 0);
}

function base64(floats) {
  const bytes = new Uint8Array(floats.buffer, floats.byteOffset, floats.byteLength);
  let text = "";
  for (let i = 0; i < bytes.length; i += 0x8000) {
    text += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
  }
  return btoa(text);
}

async function complete(frame) {
  if (busy) return;
  setBusy(true);
  $("error").hidden = true;
  test.state = "running";
  try {
    await loadWeights();
    status("decoding the frame");
    const report = await app.run(
      frame.rgb.bytes, frame.rgb.name, frame.depth.bytes, frame.depth.name, frame.scale,
      frame.intrinsics ? frame.intrinsics.bytes : undefined,
      frame.intrinsics ? frame.intrinsics.name : undefined,
      status,
    );
    const { width, height } = report;
    paint($("raw"), report.raw_rgba, width, height);
    paint($("completed"), report.completed_rgba, width, height);
    $("legend").textContent =
      `Colour map: ${report.range_min.toFixed(3)} m (dark blue) to ${report.range_max.toFixed(3)} m (red); black is no reading.`;
    const prepared = report.prepare_ms > 0
      ? ` Preparing the network for ${width}×${height} (kernels compiled) took ${(report.prepare_ms / 1000).toFixed(1)} s.`
      : "";
    $("timing").textContent = `Time per frame: ${report.frame_ms.toFixed(0)} ms (${width}×${height}).${prepared}`;
    $("notes").textContent = report.notes;
    $("results").hidden = false;
    frameScale = frame.scale;
    cloud.reset();
    await cloud.draw();
    const depth = report.depth;
    Object.assign(test, {
      width, height, frame_ms: report.frame_ms, prepare_ms: report.prepare_ms, profile: app.profile(),
      depth_b64: base64(depth), state: "done",
    });
    status(`done: ${frame.rgb.name} + ${frame.depth.name}`);
    test.message = $("status").textContent;
    setBusy(false);
  } catch (e) {
    fail(e);
  }
}

async function sampleFrame() {
  const rgb = params.get("rgb") || "assets/sample/rgb.png";
  const depth = params.get("depth") || "assets/sample/depth.png";
  const intrinsics = params.get("intrinsics") || (params.get("rgb") ? null : "assets/sample/intrinsics.json");
  status("fetching the frame");
  return {
    rgb: { bytes: await fetchBytes(rgb), name: baseName(rgb) },
    depth: { bytes: await fetchBytes(depth), name: baseName(depth) },
    intrinsics: intrinsics ? { bytes: await fetchBytes(intrinsics), name: baseName(intrinsics) } : null,
    scale: Number(params.get("scale") || 1000),
  };
}

async function chosenFrame() {
  const rgb = await fileBytes($("rgb"));
  const depth = await fileBytes($("depth"));
  if (!rgb || !depth) throw new Error("Choose an RGB image and a raw depth map first");
  return {
    rgb, depth, intrinsics: await fileBytes($("intrinsics")), scale: Number($("scale").value),
  };
}

let frameScale = 1000;
function download(bytes, name, type) {
  const link = document.createElement("a");
  link.href = URL.createObjectURL(new Blob([bytes], { type }));
  link.download = name;
  link.click();
  setTimeout(() => URL.revokeObjectURL(link.href), 1000);
}

// The point-cloud view: wgpu draws it (on the network's device) and the page paints the
// pixels on a 2-D canvas; at most one draw is in flight, the latest turn wins.
const cloud = {
  yaw: 0.45, pitch: -0.25, zoom: 1, drawing: false, again: false,
  // A quarter-turn's worth off the camera's own view, so that depth shows at once.
  reset() { this.yaw = 0.45; this.pitch = -0.25; this.zoom = 1; },
  async draw() {
    if (!app) return;
    if (this.drawing) { this.again = true; return; }
    this.drawing = true;
    try {
      do {
        this.again = false;
        const pixels = await app.draw_cloud(this.yaw, this.pitch, this.zoom);
        paint($("cloud"), pixels, app.view_width(), app.view_height());
      } while (this.again);
    } catch (e) {
      fail(e);
    } finally {
      this.drawing = false;
    }
  },
};

function orbitControls(canvas) {
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = { x: e.clientX, y: e.clientY }; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag || busy) return;
    cloud.yaw += (e.clientX - drag.x) * 0.01;
    cloud.pitch = Math.max(-1.5, Math.min(1.5, cloud.pitch + (e.clientY - drag.y) * 0.01));
    drag = { x: e.clientX, y: e.clientY };
    cloud.draw();
  });
  canvas.addEventListener("wheel", (e) => {
    if (busy) return;
    e.preventDefault();
    cloud.zoom = Math.max(0.05, Math.min(20, cloud.zoom * Math.exp(e.deltaY * 0.001)));
    cloud.draw();
  }, { passive: false });
}

async function main() {
  try {
    status("loading the WebAssembly module");
    await init();
    status("opening WebGPU");
    app = await start($("cloud").width, $("cloud").height);
    if (params.get("profile")) app.set_profile(params.get("profile"));
    // wgpu's adapter info is mostly empty on the web; the browser's own says more.
    const info = (await navigator.gpu.requestAdapter())?.info;
    const named = info ? [info.vendor, info.architecture, info.description].filter(Boolean).join(", ") : "";
    $("adapter").textContent = `GPU: ${named || app.adapter()} (WebGPU), ${app.profile()} kernel profile.`;
    test.adapter = $("adapter").textContent;
    status("ready: run the bundled sample or choose a frame");
    test.state = "ready";
    setBusy(false);
  } catch (e) {
    fail(e);
    return;
  }
  orbitControls($("cloud"));
  await cloud.draw();
  $("sample").addEventListener("click", async () => {
    try { await complete(await sampleFrame()); } catch (e) { fail(e); }
  });
  $("run").addEventListener("click", async () => {
    try { await complete(await chosenFrame()); } catch (e) { fail(e); }
  });
  $("download-exr").addEventListener("click", () => {
    try { download(app.completed_exr(), "completed-depth.exr", "image/x-exr"); } catch (e) { fail(e); }
  });
  $("download-png").addEventListener("click", () => {
    try { download(app.completed_png16(frameScale), "completed-depth.png", "image/png"); } catch (e) { fail(e); }
  });
  if (params.get("autorun")) {
    try { await complete(await sampleFrame()); } catch (e) { fail(e); }
  }
}

main();
