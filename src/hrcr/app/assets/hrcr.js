window.hrcr = (function () {
  const S = {payload: null, run: null, frame: -1, anchorT: 0, anchorF: 0, speed: 1,
             playing: false, ready: false, lastSet: -1, drawn: 0, firstPlayAt: null,
             loadedAt: null};
  function gd(id) {
    const el = document.getElementById(id);
    if (!el) return null;
    return el.classList.contains('js-plotly-plot') ? el : el.querySelector('.js-plotly-plot');
  }
  function label(k) {
    const p = S.payload;
    if (!p) return '';
    return 't = ' + p.times[k].toFixed(2) + ' s / ' + p.t_final.toFixed(2) + ' s';
  }
  function load(p) {
    S.payload = p; S.run = p ? p.run : null; S.frame = -1; S.ready = false;
    S.drawn = 0; S.firstPlayAt = null; S.loadedAt = null; S.buf = null; S.tips = null; S.colors = null;
    S.playing = !!p; anchor(0);
    if (!p) return;
    fetch(p.url).then(function (r) {
      if (!r.ok) throw new Error('frames: HTTP ' + r.status);
      return r.arrayBuffer();
    }).then(function (b) {
      if (S.run !== p.run) return;
      S.buf = new Float32Array(b, 0, p.n_data);
      S.tips = new Float32Array(b, 4 * p.n_data, 3 * p.n_frames);
      S.colors = p.colors ? new Float32Array(b, 4 * p.colors.offset,
                                             p.colors.size * p.n_frames) : null;
      S.loadedAt = performance.now();
      if (draw(0)) { S.ready = true; anchor(0); }  // else the next tick draws it
    }).catch(function (e) { console.error(e); });
  }
  function anchor(k) { S.anchorF = k; S.anchorT = performance.now(); }
  // the time cursors over the response and tension plots: plain divs moved in pixels (a
  // Plotly relayout per frame would redraw the plots)
  function cursorOn(graphId, cursorId, t) {
    const r = gd(graphId), c = document.getElementById(cursorId);
    const p = S.payload;
    if (!c) return;
    if (!r || !r._fullLayout || !r._fullLayout.xaxis || !r.layout.meta ||
        !p || r.layout.meta.run !== p.run) { c.style.display = 'none'; return; }
    const fl = r._fullLayout, xa = fl.xaxis;
    c.style.left = (xa._offset + xa.l2p(t)) + 'px';
    c.style.top = fl._size.t + 'px';
    c.style.height = fl._size.h + 'px';
    c.style.display = 'block';
  }
  function cursor(t) {
    cursorOn('response-graph', 'response-cursor', t);
    cursorOn('tension-graph', 'tension-cursor', t);
  }
  function draw(k) {
    const p = S.payload;
    if (!p || !S.buf || !window.Plotly) return false;
    const g = gd('robot-3d');
    if (!g || !g.layout || !g.layout.meta || g.layout.meta.run !== p.run) return false;
    if (g.offsetParent === null) return true;  // hidden (kinematics mode): draw later
    const F = p.n_frames;
    k = Math.max(0, Math.min(F - 1, k | 0));
    if (k === S.frame) return true;
    const xs = [], ys = [], zs = [];
    for (let t = 0; t < p.sizes.length; t++) {
      const P = p.sizes[t], o = p.offsets[t];
      xs.push(S.buf.subarray(o + k * P, o + (k + 1) * P));
      ys.push(S.buf.subarray(o + (F + k) * P, o + (F + k + 1) * P));
      zs.push(S.buf.subarray(o + (2 * F + k) * P, o + (2 * F + k + 1) * P));
    }
    xs.push(S.tips.subarray(0, k + 1));
    ys.push(S.tips.subarray(F, F + k + 1));
    zs.push(S.tips.subarray(2 * F, 2 * F + k + 1));
    const idx = p.traces.concat([p.travelled]);
    const upd = {x: xs, y: ys, z: zs};
    if (S.colors) {  // cable colours (tension) of this frame; the other traces keep theirs
      const P = p.colors.size;
      upd['line.color'] = idx.map(function (i) {
        if (i === p.colors.trace) return Array.from(S.colors.subarray(k * P, (k + 1) * P));
        return g.data[i].line ? g.data[i].line.color : undefined;
      });
    }
    window.Plotly.restyle(g, upd, idx);
    cursor(p.times[k]);
    S.frame = k; S.drawn++;
    if (S.firstPlayAt === null && k > 0 && S.playing) S.firstPlayAt = performance.now();
    return true;
  }
  // one clientside controller for play / pause / scrub / speed / new runs
  function control(nClicks, payload, nTicks, sliderValue, speed, mode) {
    const nu = window.dash_clientside.no_update;
    const ctx = window.dash_clientside.callback_context;
    const trig = (ctx.triggered || []).map(function (t) { return t.prop_id; }).join(' ');
    if (speed) S.speed = +speed;
    if ((payload ? payload.run : null) !== S.run) {
      load(payload);
      if (!payload) return [0, true, 'Play', ''];
      draw(0);
      S.lastSet = 0;
      return [0, false, 'Pause', label(0)];
    }
    const p = S.payload;
    if (!p) return [nu, true, 'Play', nu];
    const F = p.n_frames;
    if (trig.indexOf('mode') >= 0 || mode !== 'sim') {  // kinematics mode: pause
      S.playing = false;
      return [nu, true, 'Play', nu];
    }
    // The outputs describe the state, not the change: Dash drops the outputs of a call
    // that a newer call of this callback supersedes before they are applied, after its
    // side effects (draw, lastSet) happened, so every call returns the shown frame's
    // label (a call that changes nothing repeats it)
    const shown = S.frame >= 0 ? label(S.frame) : nu;
    if (trig.indexOf('play-btn') >= 0) {
      S.playing = !S.playing;
      if (S.playing) { anchor(S.frame >= F - 1 ? 0 : Math.max(S.frame, 0)); }
      return [nu, !S.playing, S.playing ? 'Pause' : 'Play', shown];
    }
    if (trig.indexOf('anim-speed') >= 0) { anchor(Math.max(S.frame, 0)); return [nu, nu, nu, shown]; }
    if (trig.indexOf('frame-slider') >= 0 && trig.indexOf('anim-interval') < 0) {
      if (sliderValue === null || sliderValue === undefined) return [nu, nu, nu, shown];
      const k = Math.max(0, Math.min(F - 1, sliderValue | 0));
      if (sliderValue !== S.lastSet) { draw(k); anchor(k); S.lastSet = sliderValue; }
      return [nu, nu, nu, label(k)];
    }
    // a tick of the playback clock
    if (!S.playing) return [nu, true, 'Play', shown];
    if (!S.ready) {
      if (draw(0) || S.frame === 0) { S.ready = true; anchor(0); }
      return [nu, nu, nu, nu];
    }
    let k = S.anchorF + Math.floor((performance.now() - S.anchorT) / 1000 * S.speed / p.dt);
    let done = false;
    if (k >= F - 1) { k = F - 1; done = true; S.playing = false; }
    draw(k);
    S.lastSet = k;
    return [k, done, done ? 'Play' : 'Pause', label(k)];
  }
  return {control: control, draw: draw, state: function () {
    return {run: S.run, frame: S.frame, playing: S.playing, drawn: S.drawn,
            n_frames: S.payload ? S.payload.n_frames : 0, firstPlayAt: S.firstPlayAt,
            loadedAt: S.loadedAt, tension: !!S.colors};
  }};
})();
