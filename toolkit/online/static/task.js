/* The category-learning session in the browser (embryo-toolkit, `embryo web`).
 *
 * One jsPsych 8 timeline runs the schedule the site or the study server gives: the phase
 * screens, the training trials with feedback, block breaks, the test, the end. Every image is
 * fetched, hashed (Web Crypto SHA-256) and compared with the site's record before the first
 * trial; a mismatch stops the page. A trial is timed by requestAnimationFrame: its onset is
 * the timestamp of the frame the image was drawn for, its frames are counted, and an interval
 * longer than 1.5 refresh periods is a dropped frame; the refresh rate is measured before the
 * first screen. Each finished trial is saved at once: posted to `embryo serve` (queued in
 * localStorage and retried until the server takes it), appended to the JATOS result data, or
 * kept in localStorage and offered as the data file and its record at the end (standalone).
 */
"use strict";

(function () {
  const statusBox = document.getElementById("embryo-status");
  const savingBox = document.getElementById("embryo-saving");
  const taskBox = document.getElementById("embryo-task");

  class Stop extends Error {}

  let running = null;  // the jsPsych instance, once the timeline runs

  function stop(message) {
    if (running) {
      const instance = running;
      running = null;
      instance.abortExperiment();  // no trial goes on behind the message
    }
    taskBox.innerHTML = "";
    statusBox.textContent = message;
    statusBox.className = "status error";
    window.embryoState = { stopped: message };
    throw new Stop(message);
  }

  function say(message) {
    statusBox.className = "status";
    statusBox.textContent = message;
  }

  /* ---------------------------------------------------------------- keys and text */

  const TO_PSYCHOPY = { " ": "space", Escape: "escape", Enter: "return", ArrowLeft: "left",
    ArrowRight: "right", ArrowUp: "up", ArrowDown: "down", Tab: "tab", Backspace: "backspace" };
  const TO_BROWSER = Object.fromEntries(Object.entries(TO_PSYCHOPY).map(([b, p]) => [p, b]));

  function keyName(event) {
    const named = TO_PSYCHOPY[event.key];
    if (named) return named;
    return event.key.toLowerCase();
  }

  function browserKey(name) {
    return TO_BROWSER[name] || name;
  }

  function keysText(keys) {
    return Object.entries(keys)
      .map(([category, key]) => `${key.length === 1 ? key.toUpperCase() : key} for ${category}`)
      .join(" or ");
  }

  function fill(template, values) {
    // The config's templates use Python's str.format with named fields only ({{ and }} are
    // literal braces); the config was checked when the site was built.
    return template.replace(/\{\{|\}\}|\{(\w+)\}/g, (all, name) =>
      all === "{{" ? "{" : all === "}}" ? "}" : String(values[name]));
  }

  function escapeHtml(text) {
    return text.replace(/[&<>"']/g, (c) =>
      ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
  }

  const rgb = (c) => `rgb(${c[0]}, ${c[1]}, ${c[2]})`;

  /* ---------------------------------------------------------------- files */

  async function getJSON(url, what) {
    let response;
    try {
      response = await fetch(url, { cache: "no-store" });
    } catch (error) {
      stop(`Cannot load ${what} (${url}): ${error.message}`);
    }
    if (!response.ok) stop(`Cannot load ${what} (${url}): HTTP ${response.status}`);
    return response.json();
  }

  function hex(buffer) {
    return Array.from(new Uint8Array(buffer), (b) => b.toString(16).padStart(2, "0")).join("");
  }

  async function loadImages(paths, files) {
    // Fetched, hashed and decoded before the first trial: what is shown is the file whose
    // sha256 the data file records.
    const images = {};
    let done = 0;
    for (const path of paths) {
      if (images[path]) continue;
      const expected = files[path];
      if (!expected) stop(`Image ${path} is not in this site's record; expected one of its files.`);
      let response;
      try {
        response = await fetch(path, { cache: "no-store" });
      } catch (error) {
        stop(`Cannot load image ${path}: ${error.message}`);
      }
      if (!response.ok) stop(`Cannot load image ${path}: HTTP ${response.status}`);
      const bytes = await response.arrayBuffer();
      const digest = hex(await crypto.subtle.digest("SHA-256", bytes));
      if (digest !== expected) {
        stop(`Image ${path} has been changed: its sha256 is ${digest.slice(0, 12)}…, ` +
             `expected ${expected.slice(0, 12)}…. The study cannot run with it.`);
      }
      const url = URL.createObjectURL(new Blob([bytes], { type: "image/png" }));
      const img = new Image();
      img.src = url;
      await img.decode();
      images[path] = { url, width: img.naturalWidth, height: img.naturalHeight };
      done += 1;
      say(`Loading images… ${done}`);
    }
    return images;
  }

  const imagePath = (t) => `${t.source === "set" ? "stimuli" : "fragments"}/${t.image}`;

  /* ---------------------------------------------------------------- display facts */

  function frame() {
    return new Promise((resolve) => requestAnimationFrame(resolve));
  }

  async function measureRefresh(count = 30) {
    const stamps = [];
    for (let i = 0; i <= count; i += 1) stamps.push(await frame());
    const gaps = stamps.slice(1).map((t, i) => t - stamps[i]).sort((a, b) => a - b);
    const median = gaps[Math.floor(gaps.length / 2)];
    return 1000 / median;
  }

  async function browserFacts(refresh, jspsychVersion) {
    const ua = navigator.userAgent;
    let brands = (navigator.userAgentData && navigator.userAgentData.brands) || [];
    if (navigator.userAgentData && navigator.userAgentData.getHighEntropyValues) {
      try {
        const high = await navigator.userAgentData.getHighEntropyValues(["fullVersionList"]);
        if (high.fullVersionList && high.fullVersionList.length) brands = high.fullVersionList;
      } catch (error) { /* the reduced user agent string will do */ }
    }
    const main = brands.find((b) => !/Not.?A.?Brand/i.test(b.brand) && b.brand !== "Chromium") ||
      brands.find((b) => !/Not.?A.?Brand/i.test(b.brand));
    const match = ua.match(/(Firefox|Edg|OPR|Chrome|Version)\/([\d.]+)/);
    const browser = main ? `${main.brand} ${main.version}` :
      match ? `${match[1] === "Version" ? "Safari" : match[1]} ${match[2]}` : "unknown";
    const os = (navigator.userAgentData && navigator.userAgentData.platform) ||
      navigator.platform || "unknown";
    return { browser, os, user_agent: ua.slice(0, 500),
      screen: `${screen.width}x${screen.height}`,
      window: `${window.innerWidth}x${window.innerHeight}`,
      pixel_ratio: window.devicePixelRatio || 1, refresh_hz: refresh,
      jspsych: jspsychVersion };
  }

  /* ---------------------------------------------------------------- the schedule */

  function truncate(trials, lastBlock) {
    // As toolkit.experiment.design.truncate_training: later training blocks go, and the
    // blocks after them are renumbered to follow lastBlock.
    const out = [];
    let number = lastBlock;
    let previous = null;
    for (const t of trials) {
      if (t.phase === "training" && t.block > lastBlock) continue;
      if (t.block <= lastBlock) { out.push(t); continue; }
      if (t.block !== previous) { number += 1; previous = t.block; }
      out.push({ ...t, block: number });
    }
    return out;
  }

  function accuracy(rows) {
    const known = rows.filter((r) => r.correct !== "" && r.correct !== null);
    if (!known.length) return null;
    return known.filter((r) => r.correct === true || r.correct === "1").length / known.length;
  }

  /* ---------------------------------------------------------------- rows */

  // Columns that the server writes as Python floats, to the microsecond, whole or not.
  const FLOATS = new Set(["morph_level", "rt", "onset", "duration", "frameRate", "frame_sd_ms",
    "t", "since_onset"]);

  function cell(value, column) {
    // As toolkit.experiment.datafile.format_row writes a value.
    if (value === null || value === undefined) return "";
    if (typeof value === "boolean") return value ? "1" : "0";
    if (typeof value === "number" && (FLOATS.has(column) || !Number.isInteger(value))) {
      return value.toFixed(6);
    }
    return String(value);
  }

  function csvLine(values) {
    return values.map((v) => (/[",\n\r]/.test(v) ? `"${v.replace(/"/g, '""')}"` : v)).join(",") + "\n";
  }

  /* ---------------------------------------------------------------- where data go */

  class ServerStore {
    // Posts each row to `embryo serve`; a post that fails on the way (the server down) is
    // kept in localStorage and retried until it is taken, in order.
    constructor(key) {
      this.key = key;
      this.queue = JSON.parse(localStorage.getItem(key) || "[]");
      this.busy = null;
    }

    async call(path, body) {
      for (let wait = 250; ; wait = Math.min(wait * 2, 2000)) {
        let response = null;
        try {
          response = await fetch(path, { method: "POST", headers: { "Content-Type": "application/json" },
            body: JSON.stringify(body) });
        } catch (error) {
          response = null;
        }
        if (response && response.ok) { savingBox.hidden = true; return response.json(); }
        // A refusal is final; a plain web server that takes no posts (404, 405, 501) is no
        // study server; anything else (the server down, a proxy's 502) is waited out.
        if (response && ((response.status >= 400 && response.status < 500) ||
                         response.status === 501)) {
          let answer = {};
          try { answer = await response.json(); } catch (error) { answer = {}; }
          if (!answer.error) {
            stop(`No study server answers at this address (HTTP ${response.status}): serve the ` +
                 "site with `embryo serve`, or add &standalone to the URL to run it without one.");
          }
          stop(`The study server refused this: ${answer.error}`);
        }
        savingBox.hidden = false;
        savingBox.textContent = "Saving… (waiting for the study server)";
        await new Promise((resolve) => setTimeout(resolve, wait));
      }
    }

    async start(body) {
      await this.flush();
      return this.call("api/start", body);
    }

    save(body) {
      this.queue.push(body);
      localStorage.setItem(this.key, JSON.stringify(this.queue));
      if (!this.busy) this.busy = this.pump().catch(() => {});  // a refusal is on screen
    }

    async pump() {
      while (this.queue.length) {
        await this.call("api/trial", this.queue[0]);
        this.queue.shift();
        localStorage.setItem(this.key, JSON.stringify(this.queue));
      }
      this.busy = null;
    }

    async flush() {
      if (!this.busy && this.queue.length) this.busy = this.pump();
      while (this.busy) await this.busy;
    }

    async end(body) {
      await this.flush();
      return this.call("api/end", body);
    }
  }

  class LocalStore {
    // Standalone (and JATOS): the page keeps the session itself. Rows go to localStorage as
    // they end (and, in JATOS, to the result data); the end offers the data file and its record.
    constructor(study, key, jatos) {
      this.study = study;
      this.key = key;
      this.jatos = jatos;
      this.state = JSON.parse(localStorage.getItem(key) || "null");
      this.appended = Promise.resolve();  // JATOS result data, appended in order
    }

    append(text) {
      this.appended = this.appended.then(() => this.jatos.appendResultData(text));
      return this.appended;
    }

    persist() { localStorage.setItem(this.key, JSON.stringify(this.state)); }

    async claim(participant, params) {
      if (this.jatos) {
        // The batch session's registry, as the set's registry.json: id -> slot. JATOS refuses
        // a patch made against an older version of it (another participant claimed first):
        // then read it again and take the next slot.
        for (let tries = 0; tries < 20; tries += 1) {
          const taken = this.jatos.batchSession.get("registry");
          if (taken && participant in taken) return taken[participant];
          const slot = taken ? Object.keys(taken).length : 0;
          try {
            if (taken) await this.jatos.batchSession.add(`/registry/${participant}`, slot);
            else await this.jatos.batchSession.add("/registry", { [participant]: slot });
            return slot;
          } catch (error) {
            await new Promise((resolve) => setTimeout(resolve, 200 + 300 * Math.random()));
          }
        }
        stop("Could not claim a counterbalanced slot in JATOS's batch session; try again.");
      }
      const given = params.get("slot");
      if (given === null) {
        stop("No counterbalanced slot: a site run without `embryo serve` or JATOS needs the " +
             `URL parameter slot (0 to ${this.study.slots - 1}).`);
      }
      if (!/^\d+$/.test(given)) stop(`Slot ${JSON.stringify(given)}: expected a whole number.`);
      return Number(given);
    }

    async start(body, params) {
      if (this.state && this.state.record.completed) {
        stop(`Participant ${body.participant} has already completed this session; expected a new id.`);
      }
      if (!this.state) {
        const slot = await this.claim(body.participant, params);
        if (slot >= this.study.slots) {
          stop(`Slot ${slot} is not in this site: it has slots 0 to ${this.study.slots - 1}; ` +
               "rebuild it with more (embryo web --slots).");
        }
        const plan = await getJSON(`slots/slot-${String(slot).padStart(3, "0")}.json`, `slot ${slot}`);
        const cfg = this.study.config;
        const date = new Date();
        const pad = (n, w = 2) => String(n).padStart(w, "0");
        const stamp = `${date.getFullYear()}-${pad(date.getMonth() + 1)}-${pad(date.getDate())}_` +
          `${pad(date.getHours())}h${pad(date.getMinutes())}.${pad(date.getSeconds())}.` +
          `${pad(date.getMilliseconds(), 3)}`;
        const stem = fill(cfg.experiment.data_file, { participant: body.participant,
          session: body.session, expName: cfg.experiment.name, date: stamp });
        const training = new Set(plan.trials.filter((t) => t.phase === "training").map((t) => t.block));
        this.state = { plan: { ...plan, stem }, rows: [], presses: [], record: {
          format: "embryo-session/1", toolkit: "embryo-toolkit", version: this.study.toolkit,
          participant: body.participant, session: body.session, date: stamp,
          expName: cfg.experiment.name, slot, completed: false, data_file: `${stem}.csv`,
          keys_file: `${stem}_keys.csv`, log_file: `${stem}.log`, columns: this.study.columns,
          key_columns: this.study.key_columns, stimulus_set: this.study.stimulus_set,
          assignment: { ...plan.assignment, participant: body.participant },
          config: cfg, config_file: this.study.config_file,
          seeds: { session: plan.seed, streams: { schedule: [plan.seed, 0], observer: [plan.seed, 1] } },
          schedule: { trials: plan.trials.length, training_blocks: training.size, sha256: plan.schedule_sha256 },
          training: { criterion: cfg.training.criterion, reached_at_block: null, blocks_run: 0 },
          fragments: cfg.fragments.enabled ? { folder: "fragments", files: Object.fromEntries(
            Object.entries(this.study.files).filter(([name]) => name.startsWith("fragments/"))
              .map(([name, sha]) => [name.slice("fragments/".length), sha])) } : null,
          trials_on_disk: 0, parts: [], info: body.info,
          site: { format: this.study.format, seed: this.study.seed } } };
      }
      const { plan, rows, record } = this.state;
      let trials = plan.trials;
      for (const block of [...new Set(trials.filter((t) => t.phase === "training").map((t) => t.block))]) {
        const inBlock = trials.filter((t) => t.block === block);
        const got = inBlock.map((t) => rows.filter((r) => r.block === String(t.block) && r.trial === String(t.trial)).pop());
        if (got.some((g) => !g)) break;
        if (this.study.config.training.criterion > 0 &&
            accuracy(got) >= this.study.config.training.criterion) { trials = truncate(trials, block); break; }
      }
      const done = new Set(rows.map((r) => `${r.block}/${r.trial}`));
      let position = trials.findIndex((t) => !done.has(`${t.block}/${t.trial}`));
      if (position < 0) position = trials.length;
      if (this.study.config.session.resume_at === "block" && position < trials.length) {
        position = trials.findIndex((t) => t.block === trials[position].block);
      }
      record.parts.push({ part: record.parts.length + 1, started: new Date().toISOString(),
        ended: null, ended_by: null, first_trial: position + 1, trials: 0,
        responder: { kind: "keyboard", device: "browser" },
        software: { toolkit: this.study.toolkit, jspsych: body.browser.jspsych,
          browser: body.browser.browser, user_agent: body.browser.user_agent },
        screen: { screen: body.browser.screen, window: body.browser.window,
          pixel_ratio: body.browser.pixel_ratio, os: body.browser.os, refresh_hz: body.browser.refresh_hz },
        display: null, timing: null, examples: this.study.config.text.examples ?
          Object.keys(plan.assignment.keys).map((category) => trials.find((t) =>
            t.phase === "training" && t.category === category)).filter(Boolean).map((t) =>
            ({ category: t.category, stimulus: t.stimulus, image: t.image,
              image_sha256: t.image_sha256, shown: 0 })) : [] });
      this.persist();
      if (this.jatos && record.parts.length === 1) {
        await this.append(csvLine(this.study.columns));
      }
      return { participant: record.participant, session: record.session, part: record.parts.length,
        slot: record.slot, keys: plan.assignment.keys, date: record.date, expName: record.expName,
        stem: plan.stem, trials, position, training_blocks: record.schedule.training_blocks,
        done: rows.map((r) => ({ block: Number(r.block), trial: Number(r.trial), phase: r.phase, correct: r.correct })) };
    }

    save(body) {
      const row = body.row;
      this.state.rows.push(row);
      this.state.presses.push(...body.presses);
      const record = this.state.record;
      record.trials_on_disk = this.state.rows.length;
      const part = record.parts[record.parts.length - 1];
      part.trials += 1;
      for (const e of part.examples) e.shown += body.examples_shown;
      this.persist();
      if (this.jatos) this.append(csvLine(this.study.columns.map((c) => row[c])));
    }

    async flush() {}

    async end(body) {
      const record = this.state.record;
      Object.assign(record.parts[record.parts.length - 1],
        { ended: new Date().toISOString(), ended_by: body.ended_by, timing: body.timing });
      record.completed = body.ended_by === "completed";
      record.training.reached_at_block = body.reached_at_block;
      for (const e of record.parts[record.parts.length - 1].examples) e.shown += body.examples_shown;
      this.state.presses.push(...body.presses);
      this.persist();
      const data = csvLine(this.study.columns) +
        this.state.rows.map((r) => csvLine(this.study.columns.map((c) => r[c]))).join("");
      const keys = csvLine(this.study.key_columns) + this.state.presses.map((p) =>
        csvLine(this.study.key_columns.map((c) => cell(c === "participant" ? record.participant :
          c === "session" ? record.session : c === "part" ? p.part : p[c], c)))).join("");
      const sidecar = JSON.stringify(record, null, 1) + "\n";
      if (this.jatos) {
        await this.appended;
        await this.jatos.uploadResultFile(sidecar, record.data_file.replace(/\.csv$/, ".json"));
        await this.jatos.uploadResultFile(keys, record.keys_file);
        return { completed: record.completed };
      }
      return { completed: record.completed, downloads: [
        [record.data_file, data, "text/csv"], [record.keys_file, keys, "text/csv"],
        [record.data_file.replace(/\.csv$/, ".json"), sidecar, "application/json"]] };
    }
  }

  /* ---------------------------------------------------------------- the trial plugin */

  function makeTrialPlugin(ctx) {
    const { ParameterType } = jsPsychModule;
    class EmbryoTrialPlugin {
      constructor(jsPsych) { this.jsPsych = jsPsych; }
      trial(display, parameters) {
        runTrial(display, parameters.trial, ctx).then((outcome) => this.jsPsych.finishTrial(outcome));
      }
    }
    EmbryoTrialPlugin.info = { name: "embryo-trial", version: "1.0.0",
      parameters: { trial: { type: ParameterType.OBJECT, default: null } }, data: {} };
    return EmbryoTrialPlugin;
  }

  function setDuring(ctx, what) {
    // What is on screen, for the key file (and for a test driving the page).
    ctx.during = what;
    if (window.embryoState) window.embryoState.during = what;
  }

  function frames(seconds, hz) {
    return seconds <= 0 ? 0 : Math.max(1, Math.floor(seconds * hz + 0.5));
  }

  function imageElement(t, ctx) {
    const img = document.createElement("img");
    const info = ctx.images[imagePath(t)];
    img.src = info.url;
    const size = ctx.cfg.fragments.size;
    const scale = t.source === "set" || size <= 0 ? ctx.setScale :
      ctx.toDevice(size) / Math.max(info.width, info.height);
    img.style.width = `${(info.width * scale) / ctx.pixelRatio}px`;
    img.style.height = `${(info.height * scale) / ctx.pixelRatio}px`;
    if (!ctx.cfg.stimulus.interpolate) img.className = "pixelated";
    return img;
  }

  function beep(ctx, correct) {
    if (!ctx.audio) return;
    const fb = ctx.cfg.feedback;
    const osc = ctx.audio.createOscillator();
    const gain = ctx.audio.createGain();
    osc.frequency.value = correct ? fb.correct_hz : fb.incorrect_hz;
    gain.gain.value = 0.2;
    osc.connect(gain).connect(ctx.audio.destination);
    osc.start();
    osc.stop(ctx.audio.currentTime + fb.sound_s);
  }

  function runTrial(display, t, ctx) {
    const cfg = ctx.cfg;
    const hz = ctx.refresh;
    const period = 1000 / hz;
    const nFix = frames(cfg.stimulus.fixation_s, hz);
    const nImage = frames(cfg.stimulus.duration_s, hz);
    const nFeedback = t.feedback ? frames(cfg.feedback.duration_s, hz) : 0;
    const responseMs = cfg.stimulus.response_s * 1000;
    const byKey = Object.fromEntries(Object.entries(ctx.keys).map(([c, k]) => [k, c]));

    display.innerHTML = "";
    const stage = document.createElement("div");
    stage.className = "stage";
    const fixation = document.createElement("div");
    fixation.className = "fixation";
    fixation.textContent = cfg.stimulus.fixation;
    const img = imageElement(t, ctx);
    img.style.visibility = "hidden";
    stage.appendChild(img);
    const prompt = document.createElement("div");
    prompt.className = "prompt";
    const feedback = document.createElement("div");
    feedback.className = "feedback";
    display.append(stage, fixation, prompt, feedback);
    const diode = ctx.diode;

    return new Promise((resolve) => {
      let phase = "fixation";
      let count = 0;
      let onset = null;
      let offset = null;
      let last = null;
      let shown = 0;
      const gaps = [];
      let response = null;
      setDuring(ctx, "fixation");
      ctx.current = { trial: t, onset: null };
      window.embryoState.stimulus = t.stimulus;
      ctx.onResponse = (event, press) => {
        if (response || (phase !== "image" && phase !== "blank")) return;
        const name = keyName(event);
        if (!(name in byKey)) return;
        press.used = true;
        response = { key: name, stamp: event.timeStamp };
      };
      function tick(stamp) {
        if (window.embryoState.stopped) return;
        if (phase === "fixation") {
          if (count >= nFix) {
            phase = "image";
            setDuring(ctx, "image");
            fixation.textContent = "";
            img.style.visibility = "visible";
            if (diode) diode.style.background = "#fff";
            prompt.textContent = ctx.prompt;
            onset = stamp;
            ctx.current.onset = stamp;
            last = stamp;
            count = 1;
          } else {
            count += 1;
          }
          requestAnimationFrame(tick);
          return;
        }
        if (phase === "image") {
          gaps.push(stamp - last);
          last = stamp;
          const elapsed = stamp - onset;
          if (response || count >= nImage || elapsed >= responseMs - period / 2) {
            img.style.visibility = "hidden";
            if (diode) diode.style.background = "#000";
            offset = stamp;
            shown = count;
            phase = "blank";
            setDuring(ctx, "blank");
          } else {
            count += 1;
          }
        }
        if (phase === "blank") {
          if (response || stamp - onset >= responseMs - period / 2) {
            prompt.textContent = "";
            phase = "feedback";
            setDuring(ctx, "feedback");
            count = 0;
            if (t.feedback) {
              const category = t.category;
              const which = !response ? "timeout" : byKey[response.key] === category ? "correct" : "incorrect";
              feedback.textContent = fill(cfg.feedback[which], { category });
              feedback.style.color = rgb(cfg.feedback[`${which}_color`]);
              if (cfg.feedback.sound) beep(ctx, which === "correct");
            }
          }
        }
        if (phase === "feedback") {
          if (count >= nFeedback) {
            display.innerHTML = "";
            ctx.onResponse = null;
            const mean = gaps.length ? gaps.reduce((a, b) => a + b, 0) / gaps.length : 0;
            const sd = gaps.length > 1 ? Math.sqrt(gaps.reduce((a, b) => a + (b - mean) ** 2, 0) /
              (gaps.length - 1)) : 0;
            ctx.allGaps.push(...gaps);
            resolve({ key: response ? response.key : "",
              rt: response ? (response.stamp - onset) / 1000 : null,
              onset: (performance.timeOrigin + onset) / 1000,
              duration: (offset - onset) / 1000, frames: shown,
              dropped_frames: gaps.filter((g) => g > 1.5 * period).length, frame_sd_ms: sd });
            return;
          }
          count += 1;
        }
        requestAnimationFrame(tick);
      }
      requestAnimationFrame(tick);
    });
  }

  /* ---------------------------------------------------------------- the session */

  async function main() {
    if (location.protocol === "file:") {
      stop("This page must be served over HTTP: `embryo serve SITE --data DIR`, or any web " +
           "server with &standalone in the URL (a file:// page cannot load its images).");
    }
    if (!(window.crypto && crypto.subtle)) {
      stop("This page must be opened over HTTPS (or on this machine, localhost): the " +
           "browser checks the images with Web Crypto, which it offers only there.");
    }
    const study = await getJSON("study.json", "the study");
    const cfg = study.config;
    document.body.style.background = rgb(cfg.window.color);
    document.body.style.color = rgb(cfg.text.color);
    document.body.style.fontSize = `${cfg.text.height}px`;

    const params = new URLSearchParams(location.search);
    let jatos = null;
    if (location.pathname.includes("/publix/")) {
      await new Promise((resolve, reject) => {
        const script = document.createElement("script");
        script.src = "jatos.js";
        script.onload = resolve;
        script.onerror = () => reject(new Error("jatos.js did not load"));
        document.head.appendChild(script);
      }).catch((error) => stop(`This page runs in JATOS but ${error.message}.`));
      await new Promise((resolve) => window.jatos.onLoad(resolve));
      jatos = window.jatos;
      for (const [k, v] of Object.entries(jatos.urlQueryParameters || {})) params.set(k, v);
    } else if (window.jatos) {
      jatos = window.jatos;
    }
    const idParam = study.id_params.find((name) => params.get(name));
    const participant = idParam ? params.get(idParam) : null;
    if (!participant) {
      stop(`No participant id: expected the URL parameter ${study.id_params.join(" or ")} ` +
           `(for example ?${study.id_params[study.id_params.length - 1]}=P01).`);
    }
    if (!/^[A-Za-z0-9_-]{1,64}$/.test(participant)) {
      stop(`Participant id ${JSON.stringify(participant)}: expected letters, digits, '-' or '_'.`);
    }
    const sessionText = params.get("session") || "1";
    if (!/^\d+$/.test(sessionText) || Number(sessionText) < 1) {
      stop(`Session ${JSON.stringify(sessionText)}: expected a whole number 1 or more.`);
    }
    const session = Number(sessionText);
    const info = {};
    for (const name of cfg.experiment.fields) if (params.get(name) !== null) info[name] = params.get(name);

    const mode = jatos ? "jatos" : params.get("standalone") !== null ? "standalone" : "serve";
    say("Measuring the display…");
    const refresh = await measureRefresh();
    const facts = await browserFacts(refresh, study.jspsych);
    const key = `embryo:${study.stimulus_set.sha256.slice(0, 16)}:${participant}:${session}`;
    const store = mode === "serve" ? new ServerStore(`${key}:queue`) :
      new LocalStore(study, `${key}:${mode}`, jatos);
    // Every image is checked before anything is recorded: a changed file stops the page
    // with no slot claimed and no data file begun.
    const images = await loadImages(Object.keys(study.files), study.files);
    const plan = await store.start({ participant, session, browser: facts, info }, params);

    const keys = plan.keys;
    let trials = plan.trials;
    const examples = [];
    if (cfg.text.examples) {
      for (const [category, k] of Object.entries(keys)) {
        const first = trials.find((t) => t.phase === "training" && t.category === category);
        if (first) examples.push([first, `${category}: ${k.length === 1 ? k.toUpperCase() : k}`]);
      }
    }
    say("");

    // Sizes: a set image's largest side is `stimulus.size` in its units (0: its own pixels);
    // a fragment is scaled as its source image is, unless `fragments.size` is given.
    const pixelRatio = window.devicePixelRatio || 1;
    const toDevice = (size) => {
      const units = cfg.stimulus.units;
      const h = window.innerHeight * pixelRatio;
      return units === "pix" ? size : units === "height" ? size * h : size * h / 2;
    };
    const setScale = cfg.stimulus.size > 0 ? toDevice(cfg.stimulus.size) / study.reference_px : 1;
    const ctx = { cfg, keys, images, refresh, pixelRatio, setScale, toDevice,
      prompt: fill(cfg.text.prompt, { keys: keysText(keys) }), during: "screen:instructions",
      current: null, onResponse: null, allGaps: [], audio: null, diode: null };
    if (cfg.photodiode.enabled) {
      const diode = document.createElement("div");
      diode.className = "photodiode";
      const side = `${cfg.photodiode.size_px / pixelRatio}px`;
      Object.assign(diode.style, { width: side, height: side });
      const [vertical, horizontal] = cfg.photodiode.corner.split("-");
      diode.style[vertical] = "0";
      diode.style[horizontal] = "0";
      document.body.appendChild(diode);
      ctx.diode = diode;
    }

    // Every key press, with what was on screen: the key file.
    let presses = [];
    let sessionTrial = null;
    const quitKeys = cfg.keys.quit;
    let quitting = false;
    document.addEventListener("keydown", (event) => {
      if (event.repeat) return;
      const name = keyName(event);
      const onset = ctx.current && ctx.current.onset !== null && sessionTrial !== null ?
        ctx.current.onset : null;
      const press = { part: plan.part, session_trial: ctx.during.startsWith("screen:") ? null : sessionTrial,
        during: ctx.during, key: name, t: (performance.timeOrigin + event.timeStamp) / 1000,
        since_onset: onset === null || ctx.during.startsWith("screen:") ? null : (event.timeStamp - onset) / 1000,
        used: false };
      presses.push(press);
      if (quitKeys.includes(name)) { press.used = true; quitting = true; }
      if (ctx.onResponse) ctx.onResponse(event, press);
      if (ctx.during.startsWith("screen:") && name === cfg.keys.advance) press.used = true;
    }, true);

    let examplesShown = 0;
    const done = {};
    for (const r of plan.done) done[`${r.block}/${r.trial}`] = r;
    let reachedAt = null;
    let trainingBlocks = plan.training_blocks;
    const texts = cfg.text;
    const keysLine = keysText(keys);
    const screens = { training: ["instructions", fill(texts.instructions, { keys: keysLine })],
      test: ["test", fill(texts.test, { keys: keysLine })],
      fragment: ["fragments", fill(texts.fragments, { keys: keysLine })] };

    // The state machine the timeline loops over: before each trial, maybe a screen.
    const state = { index: plan.position, shownPhase: null, screen: null, trial: null,
      breakAfter: null, ended: false };
    window.embryoState = { mode, participant, part: plan.part, slot: plan.slot, keys,
      trials: trials.length,
      position: plan.position, index: plan.position, screen: null, saved: 0, done: false };
    function prepare() {
      state.screen = null;
      state.trial = null;
      if (state.breakAfter !== null) {
        const b = state.breakAfter;
        state.breakAfter = null;
        state.screen = ["block_break", fill(texts.block_break, { block: b.block, blocks: trainingBlocks,
          accuracy: b.accuracy === null ? "-" : Math.round(100 * b.accuracy) })];
        return true;
      }
      if (state.index >= trials.length) return false;
      const t = trials[state.index];
      if (t.phase !== state.shownPhase) {
        state.shownPhase = t.phase;
        state.screen = screens[t.phase];
        if (t.phase === "training" && examples.length) state.examples = true;
      }
      state.trial = t;
      return true;
    }

    function screenHtml() {
      const [name, text] = state.screen;
      let html = `<div class="screen" style="max-width:${texts.wrap}px">${escapeHtml(text)}`;
      if (state.examples && name === "instructions") {
        html += '<div class="examples">' + examples.map(([t, caption]) => {
          const i = images[imagePath(t)];
          const w = (i.width * setScale) / pixelRatio;
          const h = (i.height * setScale) / pixelRatio;
          return `<figure><img src="${i.url}" style="width:min(${w}px, 40vw, ${(33 * w) / h}vh)"` +
            `${cfg.stimulus.interpolate ? "" : ' class="pixelated"'}><figcaption>${escapeHtml(caption)}</figcaption></figure>`;
        }).join("") + "</div>";
        state.examples = false;
        examplesShown += 1;
      }
      return html + "</div>";
    }

    function finishTrial(t, outcome) {
      const index = state.index + 1;
      const response = outcome.key ? Object.entries(keys).find(([, k]) => k === outcome.key)[0] : "";
      const row = { participant, session, part: plan.part, block: t.block, phase: t.phase,
        trial: t.trial, session_trial: index, stimulus: t.stimulus, category: t.category,
        morph_level: t.morph_level, image: t.image, image_sha256: t.image_sha256, key: outcome.key,
        response, correct: t.category ? response === t.category : null, rt: outcome.rt,
        onset: outcome.onset, duration: outcome.duration, frames: outcome.frames,
        dropped_frames: outcome.dropped_frames, date: plan.date, expName: plan.expName,
        psychopyVersion: `jspsych-${study.jspsych}`, frameRate: Math.round(refresh * 1000) / 1000,
        browser: facts.browser, os: facts.os, screen: facts.screen,
        window: `${window.innerWidth}x${window.innerHeight}`, pixel_ratio: pixelRatio,
        fullscreen: Boolean(document.fullscreenElement), frame_sd_ms: outcome.frame_sd_ms };
      const text = Object.fromEntries(study.columns.map((c) => [c, cell(row[c], c)]));
      const sent = presses;
      presses = [];
      store.save({ participant, session, part: plan.part, session_trial: index, block: t.block,
        phase: t.phase, trial: t.trial, stimulus: t.stimulus, image: t.image,
        image_sha256: t.image_sha256, key: outcome.key, rt: outcome.rt, onset: outcome.onset,
        duration: outcome.duration, frames: outcome.frames, dropped_frames: outcome.dropped_frames,
        frame_sd_ms: outcome.frame_sd_ms, window: row.window, fullscreen: row.fullscreen,
        presses: sent, examples_shown: examplesShown, row: text });
      examplesShown = 0;
      done[`${t.block}/${t.trial}`] = { block: t.block, trial: t.trial, phase: t.phase, correct: text.correct };
      window.embryoState.saved += 1;
      const next = trials[state.index + 1];
      if (!next || next.block !== t.block) {
        const blockRows = trials.filter((u) => u.block === t.block).map((u) => done[`${u.block}/${u.trial}`])
          .filter(Boolean);
        const acc = accuracy(blockRows);
        if (t.phase === "training" && cfg.training.criterion > 0 && acc !== null &&
            acc >= cfg.training.criterion) {
          trials = truncate(trials, t.block);
          reachedAt = t.block;
          trainingBlocks = t.block;
        }
        const after = trials[state.index + 1];
        if (after && after.phase === t.phase) state.breakAfter = { block: t.block, accuracy: acc };
      }
      state.index += 1;
      window.embryoState.index = state.index;
      window.embryoState.trials = trials.length;
    }

    try {
      if (cfg.feedback.sound) ctx.audio = new AudioContext();
    } catch (error) {
      ctx.audio = null;
    }
    const jsPsych = initJsPsych({ display_element: taskBox });
    const TrialPlugin = makeTrialPlugin(ctx);
    const advance = [browserKey(cfg.keys.advance), ...quitKeys.map(browserKey)];
    const quitIfAsked = () => { if (quitting) jsPsych.abortExperiment(); };
    const timeline = [{
      timeline: [
        { timeline: [{ type: jsPsychHtmlKeyboardResponse, choices: advance,
          stimulus: () => screenHtml(),
          on_start: () => { setDuring(ctx, `screen:${state.screen[0]}`); window.embryoState.screen = state.screen[0]; },
          on_finish: () => {
            window.embryoState.screen = null;
            if (cfg.window.fullscr && !document.fullscreenElement && document.documentElement.requestFullscreen) {
              document.documentElement.requestFullscreen().catch(() => {});
            }
            if (ctx.audio && ctx.audio.state === "suspended") ctx.audio.resume();
            quitIfAsked();
          } }],
        conditional_function: () => state.screen !== null },
        { timeline: [{ type: TrialPlugin, trial: () => state.trial,
          on_start: () => { sessionTrial = state.index + 1; },
          on_finish: (data) => { finishTrial(state.trial, data); quitIfAsked(); } }],
        conditional_function: () => state.trial !== null && !quitting }],
      loop_function: () => !quitting && prepare() }];
    prepare();
    running = jsPsych;
    await jsPsych.run(timeline);
    if (window.embryoState.stopped) return;
    running = null;

    const endedBy = quitting ? "escape" : "completed";
    const sorted = [...ctx.allGaps].sort((a, b) => a - b);
    const pick = (q) => (sorted.length ? sorted[Math.min(sorted.length - 1, Math.floor(q * sorted.length))] : null);
    const timing = { refresh_hz: refresh, measured_by: "requestAnimationFrame",
      frame_ms: { median: pick(0.5), p99: pick(0.99), max: sorted.length ? sorted[sorted.length - 1] : null },
      dropped_frames: ctx.allGaps.filter((g) => g > 1500 / refresh).length, frames: ctx.allGaps.length };
    setDuring(ctx, "screen:end");
    window.embryoState.screen = "end";
    taskBox.innerHTML = `<div class="screen end" style="max-width:${texts.wrap}px">` +
      `${escapeHtml(quitting ? "The session was ended." : texts.end)}</div>`;
    say("");
    savingBox.hidden = false;
    savingBox.textContent = "Saving…";
    const answer = await store.end({ participant, session, part: plan.part, ended_by: endedBy,
      timing, presses, examples_shown: examplesShown, reached_at_block: reachedAt });
    savingBox.hidden = true;
    window.embryoState.done = true;
    window.embryoState.completed = answer.completed;
    if (answer.downloads) {
      const links = answer.downloads.map(([name, text, type]) => {
        const url = URL.createObjectURL(new Blob([text], { type }));
        return `<a href="${url}" download="${escapeHtml(name)}">${escapeHtml(name)}</a>`;
      });
      taskBox.querySelector(".screen").insertAdjacentHTML("beforeend",
        `<p style="cursor:default">Save your data files: ${links.join(" · ")}</p>`);
      document.body.style.cursor = "default";
    }
    if (jatos && endedBy === "completed") {
      await jatos.endStudy(true, "completed");
      return;
    }
    if (study.completion_url && endedBy === "completed") {
      await new Promise((resolve) => setTimeout(resolve, texts.end_s * 1000));
      window.location.assign(study.completion_url);
    }
  }

  main().catch((error) => {
    if (!(error instanceof Stop)) {
      try { stop(`The study stopped: ${error.message}`); } catch (e) { /* shown */ }
    }
  });
})();
