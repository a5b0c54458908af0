// The bite-transfer page: the state and camera over one WebSocket, commands back (server.py).
// No library, no build step.  window.bite exposes the counters the browser test reads.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const token = new URLSearchParams(location.search).get("token") || "";
  const q = token ? "?token=" + encodeURIComponent(token) : "";
  const stats = { states: 0, frames: 0, since: performance.now(), lastState: null, replies: [] };
  window.bite = stats;
  let ws = null, overlay = {}, lastImage = null, lastStop = 0, backoff = 250;

  const PREF_STOPS = [[0, "high comfort"], [50, "comfort + efficiency (Table II)"], [100, "high efficiency"]];
  function prefLabel(v) {
    return PREF_STOPS.reduce((a, b) => (Math.abs(b[0] - v) < Math.abs(a[0] - v) ? b : a))[1];
  }

  function connect() {
    ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws" + q);
    ws.binaryType = "blob";
    ws.onopen = () => { backoff = 250; setConnection("connected", true); };
    ws.onclose = () => {
      setConnection("disconnected: reconnecting…", false);
      setTimeout(connect, backoff);
      backoff = Math.min(backoff * 2, 4000);
    };
    let received = 0;  // (this socket's: the server sends while few of its messages wait for this count)
    ws.onmessage = (ev) => {
      received += 1;
      if (ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ type: "ack", n: received }));
      if (typeof ev.data !== "string") { showFrame(ev.data); return; }
      const msg = JSON.parse(ev.data);
      if (msg.type === "state") { stats.states += 1; stats.lastState = msg; render(msg); }
      else if (msg.type === "reply") { showReply(msg); }
    };
  }

  function setConnection(text, ok) {
    const el = $("connection");
    el.textContent = text;
    el.className = "pill " + (ok ? "OK" : "WARN");
  }

  function showReply(msg) {
    stats.replies.push(msg);
    $("reply").textContent = (msg.ok ? "" : "Refused: ") + msg.message;
  }

  function send(cmd) {
    if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify(cmd)); return; }
    post(cmd).then(showReply);
  }

  function post(cmd) {
    return fetch("/api/command" + q, { method: "POST", body: JSON.stringify(cmd), keepalive: true,
                                       headers: { "Content-Type": "application/json" } })
      .then((r) => r.json()).catch((e) => ({ ok: false, message: String(e) }));
  }

  function stop() {
    const now = performance.now();
    if (now - lastStop < 300) return;  // pointerdown and click of one press
    lastStop = now;
    stats.stopAt = Date.now();
    // both paths at once: the socket may be stalled behind a frame, the POST is its own connection
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ type: "stop" }));
    post({ type: "stop" }).then(showReply);
  }

  async function showFrame(blob) {
    stats.frames += 1;
    try { lastImage = await createImageBitmap(blob); } catch (e) { return; }
    drawCamera();
  }

  function drawCamera() {
    const c = $("camera"), g = c.getContext("2d");
    if (!lastImage) return;
    if (c.width !== lastImage.width) { c.width = lastImage.width; c.height = lastImage.height; }
    g.drawImage(lastImage, 0, 0);
    g.lineWidth = 2;
    if (overlay.mouth) {
      g.strokeStyle = "#00e05a";
      g.beginPath();
      g.ellipse(overlay.mouth.u, overlay.mouth.v, Math.max(overlay.mouth.rx, 2), Math.max(overlay.mouth.ry, 2), 0, 0, 2 * Math.PI);
      g.stroke();
    }
    if (overlay.food) {
      g.strokeStyle = "#ff8c1a";
      const f = overlay.food;
      g.strokeRect(f.u0, f.v0, f.u1 - f.u0, f.v1 - f.v0);
    }
  }

  const fmt = (x, d) => (x === null || x === undefined ? "–" : Number(x).toFixed(d));

  function render(s) {
    const f = s.feed;
    $("stage").textContent = f.active ? `${f.stage}${f.detail ? ": " + f.detail : ""}` : (f.stage ? `idle (last: ${f.stage})` : "idle");
    for (const li of document.querySelectorAll("#stages li")) {
      li.classList.toggle("current", f.active && li.dataset.stage === f.stage);
      if (f.active && li.dataset.stage === f.stage) li.setAttribute("aria-current", "step"); else li.removeAttribute("aria-current");
    }
    $("bites").textContent = String(f.bites);
    $("remaining").textContent = f.remaining_cm3 === null ? "–" : `${fmt(f.remaining_cm3, 2)} cm³` +
      (f.initial_cm3 ? ` of ${fmt(f.initial_cm3, 2)}` : "");
    $("result").textContent = f.status ? `Last feed: ${f.status}: ${f.message}` : "";
    $("comfort").textContent = s.plan ? fmt(s.plan.comfort, 3) : "–";
    $("efficiency").textContent = s.plan ? fmt(s.plan.efficiency, 3) : "–";
    $("start").disabled = f.active;
    $("food").disabled = f.active || !s.food_choice;
    if (!s.food_choice) $("food").value = "";
    $("food-note").textContent = s.food_choice ? "A whole piece of the chosen food is put on the (simulated) fork at the start."
      : "This arm feeds what is on the fork: put the food on it, then start.";
    $("next").disabled = f.active;
    const wd = s.watchdog, lvl = $("watchdog-level");
    lvl.textContent = wd.level;
    lvl.className = "pill " + wd.level;
    $("watchdog-message").textContent = wd.message;
    $("reset").disabled = wd.level !== "FAULT";
    if (s.camera) {
      overlay = s.camera;
      $("camera-info").textContent = `frame ${s.camera.seq}, ${fmt(s.camera.age, 1)} s old` +
        (s.camera.mouth ? "; mouth found" : "; no mouth");
      drawCamera();
    }
    drawForce(s.force);
    const dt = (performance.now() - stats.since) / 1000;
    if (dt > 2) {
      $("rate").textContent = `${(stats.states / dt).toFixed(1)} states/s, ${(stats.frames / dt).toFixed(1)} frames/s`;
    }
  }

  function drawForce(force) {
    const c = $("force"), g = c.getContext("2d"), W = c.width, H = c.height, pad = 30;
    const top = Math.max(force.hard_limit * 1.2, ...force.f, 0.5);
    const x = (t) => pad + (W - pad - 5) * (1 + t / force.window);
    const y = (v) => H - pad - (H - 2 * pad) * (v / top);
    g.clearRect(0, 0, W, H);
    g.fillStyle = "rgba(11, 79, 168, 0.3)";
    g.fillRect(pad, y(force.dead_band), W - pad - 5, y(0) - y(force.dead_band));
    g.strokeStyle = "#b00020"; g.lineWidth = 2;
    g.beginPath(); g.moveTo(pad, y(force.hard_limit)); g.lineTo(W - 5, y(force.hard_limit)); g.stroke();
    g.strokeStyle = "#111"; g.lineWidth = 1;
    g.beginPath(); g.moveTo(pad, 5); g.lineTo(pad, H - pad); g.lineTo(W - 5, H - pad); g.stroke();
    g.fillStyle = "#111"; g.font = "12px sans-serif";
    g.fillText(`${top.toFixed(1)} N`, 2, 14); g.fillText("0", 14, H - pad); g.fillText("-10 s", pad, H - 10);
    g.fillText("now", W - 30, H - 10);
    g.strokeStyle = "#0b4fa8"; g.lineWidth = 2; g.beginPath();
    force.t.forEach((t, i) => { if (i === 0) g.moveTo(x(t), y(force.f[i])); else g.lineTo(x(t), y(force.f[i])); });
    g.stroke();
    $("band-value").textContent = `${force.dead_band} N`;
    $("limit-value").textContent = `${force.hard_limit} N`;
  }

  function feedCommand(type) {
    const cmd = { type, method: $("method").value, preference: Number($("preference").value) / 100 };
    if (type === "start") {
      cmd.max_bites = Math.round(Number($("max-bites").value));
      cmd.food = $("food").value;
    }
    send(cmd);
  }

  $("stop").addEventListener("pointerdown", stop);
  $("stop").addEventListener("click", stop);
  $("start").addEventListener("click", () => feedCommand("start"));
  $("next").addEventListener("click", () => feedCommand("next_bite"));
  $("reset").addEventListener("click", () => send({ type: "reset" }));
  $("preference").addEventListener("input", (e) => {
    const label = prefLabel(Number(e.target.value));
    $("preference-label").textContent = label;
    e.target.setAttribute("aria-valuetext", label);
  });
  connect();
})();
