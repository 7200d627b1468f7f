// The offline page's player (shoulder.viewer.html): unpacks the scene, replays meshcat's commands for the
// objects of one skeleton, and poses them frame by frame from the chosen GH law's arrays. No network.
"use strict";

const TYPES = { f32: Float32Array, u8: Uint8Array };
const SVG = "http://www.w3.org/2000/svg";

async function unpack(text) {
  const raw = Uint8Array.from(atob(text), (c) => c.charCodeAt(0));
  const stream = new Blob([raw]).stream().pipeThrough(new DecompressionStream("gzip"));
  const buf = await new Response(stream).arrayBuffer();
  const n = new DataView(buf).getUint32(0, true);
  const manifest = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 8, n)));
  const get = (s) => new TYPES[s[0]](buf, 8 + n + s[1], s[2]);
  return { manifest, get };
}

function svg(tag, attrs, parent) {
  const el = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) el.setAttribute(k, v);
  if (parent) parent.appendChild(el);
  return el;
}

const pts = (a, m) => { // flat (u, v) pairs in mm -> an SVG points string, v up
  const out = [];
  for (let i = 0; i + 1 < a.length; i += 2) if (isFinite(a[i])) out.push(`${(m * a[i]).toFixed(3)},${(-m * a[i + 1]).toFixed(3)}`);
  return out.join(" ");
};
const rgb = (c, i) => `rgb(${c[3 * i]},${c[3 * i + 1]},${c[3 * i + 2]})`;

class Closeup {
  // The face-on glenoid: rim, pressure tiles, clearance circle and the head centre's trace (magnified),
  // the contact point and the in-plane part of the GH force.
  constructor(root, caption) {
    this.root = root;
    this.caption = caption;
  }

  build(c, get) {
    const root = this.root;
    root.replaceChildren();
    this.c = c;
    this.m = c.magnification;
    this.trace = get(c.trace_mm);
    this.contact = get(c.contact_mm);
    this.on_cap = get(c.on_cap);
    this.force = get(c.force_N);
    const rim = get(c.rim_mm);
    svg("polygon", { points: pts(rim, 1), class: "cap" }, root);
    this.tiles = [];
    if (c.tiles_mm) {
      this.tile_colours = get(c.tile_colours);
      const t = get(c.tiles_mm);
      for (let i = 0; i < t.length / 8; i++) this.tiles.push(svg("polygon", { points: pts(t.subarray(8 * i, 8 * i + 8), 1), class: "tile" }, root));
      this.centroid = get(c.centroid_mm);
      svg("polyline", { points: pts(this.centroid, 1), class: "centroid-path" }, root);
    }
    this.rim = svg("polygon", { points: pts(rim, 1), class: "rim" }, root);
    svg("line", { x1: -2, y1: 0, x2: 2, y2: 0, class: "axis" }, root);
    svg("line", { x1: 0, y1: -2, x2: 0, y2: 2, class: "axis" }, root);
    if (c.clearance_mm > 0) svg("circle", { cx: 0, cy: 0, r: this.m * c.clearance_mm, class: "clearance" }, root);
    svg("polyline", { points: pts(this.trace, this.m), class: "trace" }, root);
    this.head = svg("circle", { r: 0.9, class: "head" }, root);
    this.arrow = svg("line", { class: "force", "marker-end": "url(#arrowhead)" }, root);
    this.point = svg("circle", { r: 1.1, class: "contact" }, root);
    // The scale bar: 10 mm of glenoid, which is 10/m mm of head travel on the magnified trace.
    svg("line", { x1: -24, y1: 24, x2: -14, y2: 24, class: "scalebar" }, root);
    svg("text", { x: -24, y: 22.6, class: "label" }, root).textContent = `10 mm · head path ×${this.m}: ${(10 / this.m).toPrecision(2)} mm`;
    svg("text", { x: 18.2, y: -0.6, class: "label" }, root).textContent = "ant →";
    svg("text", { x: -2.5, y: -22.5, class: "label" }, root).textContent = "↑ sup";
  }

  show(k) {
    const c = this.c;
    for (let i = 0; i < this.tiles.length; i++) this.tiles[i].setAttribute("fill", rgb(this.tile_colours, k * this.tiles.length + i));
    const field = !this.tiles.length || isFinite(this.centroid[2 * k]);
    this.rim.classList.toggle("off", !field);
    this.head.setAttribute("cx", this.m * this.trace[2 * k]);
    this.head.setAttribute("cy", -this.m * this.trace[2 * k + 1]);
    const [u, v] = [this.contact[2 * k], this.contact[2 * k + 1]];
    const [fu, fv, fn] = [this.force[3 * k], this.force[3 * k + 1], this.force[3 * k + 2]];
    this.point.setAttribute("cx", u);
    this.point.setAttribute("cy", -v);
    this.point.classList.toggle("off", !this.on_cap[k]);
    this.arrow.setAttribute("x1", u);
    this.arrow.setAttribute("y1", -v);
    this.arrow.setAttribute("x2", u + c.arrow_mm_per_N * fu);
    this.arrow.setAttribute("y2", -(v + c.arrow_mm_per_N * fv));
    const f = Math.hypot(fu, fv, fn);
    const d = Math.hypot(this.trace[2 * k], this.trace[2 * k + 1]);
    this.caption.textContent = `GH force ${f.toFixed(0)} N (compression ${fn.toFixed(0)} N, shear ${Math.hypot(fu, fv).toFixed(0)} N)` +
      ` · head centre ${d.toFixed(2)} mm from the glenoid centre${this.on_cap[k] ? "" : " · force beyond the rim"}${field ? "" : " · no pressure field"}`;
  }
}

class Player {
  constructor(viewer, manifest, get) {
    this.viewer = viewer;
    this.M = manifest;
    this.get = get;
    this.THREE = MeshCat.THREE;
    const node = (p) => viewer.scene_tree.find(p.split("/").filter((s) => s.length)).object;
    const mat = (p) => node(p + "/<object>").material;
    const L = manifest.laws[0];
    this.pose_nodes = L.poses.map(([p]) => node(p));
    this.colour_materials = L.colours.map(([p]) => mat(p));
    this.line_objects = L.lines.map(([p]) => node(p + "/<object>"));
    this.tubes = []; // [bundle] -> [tube group]
    this.tube_materials = [];
    L.bundles.paths.forEach((p, b) => {
      const n = L.bundles.nv[b] - 1;
      this.tubes.push([...Array(n).keys()].map((j) => node(`${p}/${j}`)));
      this.tube_materials.push([...Array(n).keys()].map((j) => mat(`${p}/${j}`)));
    });
    this.closeup = new Closeup(document.getElementById("glenoid-drawing"), document.getElementById("closeup-caption"));
    this.k = 0;
    this.playing = false;
  }

  setLaw(i) {
    const L = this.M.laws[i];
    this.law = i;
    this.L = {
      time: this.get(L.time_s), elevation: this.get(L.elevation_deg),
      poses: L.poses.map(([, s]) => this.get(s)), colours: L.colours.map(([, s]) => this.get(s)),
      vertices: this.get(L.bundles.vertices), bundle_colours: this.get(L.bundles.colours), nv: L.bundles.nv, label: L.label,
    };
    L.lines.forEach(([, s], j) => {
      const g = this.line_objects[j].geometry;
      g.setAttribute("position", new this.THREE.BufferAttribute(this.get(s).slice(), 3));
      g.computeBoundingSphere();
    });
    this.closeup.build(L.closeup, this.get);
    const slider = document.getElementById("slider");
    slider.max = this.L.time.length - 1;
    this.show(Math.min(this.k, this.L.time.length - 1));
  }

  show(k) {
    const L = this.L;
    this.k = k;
    this.pose_nodes.forEach((o, j) => {
      const a = L.poses[j], i = 10 * k;
      o.position.set(a[i], a[i + 1], a[i + 2]);
      o.quaternion.set(a[i + 3], a[i + 4], a[i + 5], a[i + 6]);
      o.scale.set(a[i + 7], a[i + 8], a[i + 9]);
    });
    this.colour_materials.forEach((m, j) => m.color.setRGB(L.colours[j][3 * k] / 255, L.colours[j][3 * k + 1] / 255, L.colours[j][3 * k + 2] / 255));
    const total = L.nv.reduce((s, n) => s + n, 0);
    let v0 = 3 * k * total;
    const nb = L.nv.length;
    for (let b = 0; b < nb; b++) {
      const c = L.bundle_colours, ci = 3 * (k * nb + b);
      for (let j = 0; j < L.nv[b] - 1; j++) {
        const p = v0 + 3 * j, V = L.vertices;
        const dx = V[p + 3] - V[p], dy = V[p + 4] - V[p + 1], dz = V[p + 5] - V[p + 2];
        const len = Math.hypot(dx, dy, dz);
        const [ux, uy, uz] = len > 1e-12 ? [dx / len, dy / len, dz / len] : [0, 1, 0];
        let q = [uz, 0, -ux, 1 + uy]; // the shortest turn of y onto u (as shoulder.viewer.poses.quaternion_y_to)
        if (q[3] < 1e-9) q = [1, 0, 0, 0];
        const qn = Math.hypot(...q);
        const o = this.tubes[b][j];
        o.position.set(V[p] + dx / 2, V[p + 1] + dy / 2, V[p + 2] + dz / 2);
        o.quaternion.set(q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn);
        o.scale.set(1, Math.max(len, 1e-6), 1);
        this.tube_materials[b][j].color.setRGB(c[ci] / 255, c[ci + 1] / 255, c[ci + 2] / 255);
      }
      v0 += 3 * L.nv[b];
    }
    this.closeup.show(k);
    document.getElementById("slider").value = k;
    document.getElementById("readout").textContent =
      `t = ${L.time[k].toFixed(2)} s · elevation ${L.elevation[k].toFixed(1)}° · frame ${k + 1}/${L.time.length}`;
    this.viewer.set_dirty();
  }

  play(on) {
    this.playing = on;
    document.getElementById("play").textContent = on ? "❚❚" : "▶";
    if (!on) return;
    const t = this.L.time;
    let start = performance.now() - 1000 * (t[this.k] - t[0]);
    const step = (now) => {
      if (!this.playing) return;
      let s = (now - start) / 1000 + t[0];
      if (s > t[t.length - 1] + 0.5) { start = now; s = t[0]; } // loop after half a second on the last frame
      let k = this.k;
      while (k + 1 < t.length && t[k + 1] <= s) k++;
      if (s < t[k]) k = 0;
      if (k !== this.k) this.show(k);
      requestAnimationFrame(step);
    };
    requestAnimationFrame(step);
  }

  setView(name) {
    this.viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position", this.M.views[name]);
    this.viewer.controls.update();
    this.viewer.set_dirty();
  }
}

async function start(text) {
  const { manifest, get } = await unpack(text);
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  for (const c of manifest.commands) viewer.handle_command_bytearray(get(c).slice());
  const player = new Player(viewer, manifest, get);
  const laws = document.getElementById("laws");
  manifest.laws.forEach((L, i) => {
    const label = document.createElement("label");
    label.innerHTML = `<input type="radio" name="law" value="${i}"${i ? "" : " checked"}> ${L.label}`;
    label.firstChild.addEventListener("change", () => player.setLaw(i));
    laws.appendChild(label);
  });
  const views = document.getElementById("views");
  for (const name of Object.keys(manifest.views)) {
    const b = document.createElement("button");
    b.textContent = name;
    b.addEventListener("click", () => player.setView(name));
    views.appendChild(b);
  }
  document.getElementById("slider").addEventListener("input", (e) => { player.play(false); player.show(+e.target.value); });
  document.getElementById("play").addEventListener("click", () => player.play(!player.playing));
  const q = new URLSearchParams(location.search);
  const law = Math.max(0, manifest.laws.findIndex((L) => L.label === q.get("law")));
  if (law) laws.querySelectorAll("input")[law].checked = true;
  player.k = q.has("frame") ? Math.max(0, +q.get("frame")) : 0;
  player.setLaw(law);
  if (q.has("view")) player.setView(q.get("view"));
  player.play(!q.has("frame") && manifest.play);
  document.body.dataset.ready = "1";
  window.shoulderPlayer = player;
}
