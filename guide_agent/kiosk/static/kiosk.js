// The visitor kiosk page: suggestions as one types, Ask, the robot's words as they come (and
// read aloud if asked), answer buttons while the robot waits for them, the outcome, then a
// reset for the next visitor. Messages: guide_agent/kiosk/models.py.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const input = $("destination");
  const form = $("ask-form");
  const list = $("suggestions");
  const notice = $("notice");
  const log = $("log");
  const phase = $("phase");
  const outcome = $("outcome");
  const resetLine = $("reset");
  const connection = $("connection");
  const speak = $("speak");
  const groups = { follow: $("answers-follow"), seen: $("answers-seen") };
  const placeholder = log.innerHTML;

  let ws = null;
  let retryMs = 500;
  let seq = 0; // of the last suggest sent: older answers are dropped
  let picked = null; // {name, title} of the suggestion picked, while the box still shows it
  let requestId = null; // the task of this page, while it runs
  let endedId = null; // the task that just ended here: its late words are still shown
  let resetTimer = null;
  let speaking = false;
  const canSpeak = "speechSynthesis" in window && "SpeechSynthesisUtterance" in window;

  // --- the connection ------------------------------------------------------------------------

  function wsUrl() {
    const url = new URL("/ws/kiosk", location.href);
    url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    const token = new URLSearchParams(location.search).get("token");
    if (token) url.searchParams.set("token", token);
    return url.href;
  }

  function connect() {
    ws = new WebSocket(wsUrl());
    ws.onopen = () => {
      connection.textContent = "";
      retryMs = 500;
      // a visitor who asked before the page reached the robot is not ignored: the question
      // goes now (answers are not kept: a question is only answered while it is on screen)
      if (pendingAsk !== null) { const m = pendingAsk; pendingAsk = null; send(m); }
    };
    ws.onmessage = (event) => {
      try { handle(JSON.parse(event.data)); } catch (err) { console.error(err); }
    };
    ws.onclose = (event) => {
      requestId = null;
      if (event.code === 1008) {
        connection.textContent = "This page may not talk to the robot (its token is missing or wrong).";
        return;
      }
      connection.textContent = "Connection to the robot lost. Reconnecting…";
      setTimeout(connect, retryMs);
      retryMs = Math.min(retryMs * 2, 5000);
    };
  }

  let pendingAsk = null; // an ask made while the page was not connected: sent on connect

  function send(message) {
    if (ws && ws.readyState === WebSocket.OPEN) {
      ws.send(JSON.stringify(message));
      return true;
    }
    if (message.type === "ask") {
      pendingAsk = message;
      connection.textContent = "Reaching the robot… your question will follow in a moment.";
    } else {
      connection.textContent = "Not connected to the robot yet. Please wait a moment.";
    }
    return false;
  }

  // --- what the server says ------------------------------------------------------------------

  const handlers = {
    hello(m) {
      notice.textContent = m.busy ? busyText : m.ready ? "" : "The robot is not ready yet.";
      if (!m.places) $("hint").textContent = "Type where you would like to go, then press Enter or Ask.";
    },
    suggestions(m) {
      if (!m.unmatched && m.seq !== seq) return; // an answer to an older keystroke
      showSuggestions(m.items);
      notice.textContent = m.unmatched ? m.message : "";
    },
    asked(m) {
      cancelReset();
      requestId = m.request_id;
      endedId = null;
      log.textContent = "";
      hideRoute();
      addLine(`To ${m.title}, please.`, "you");
      outcome.textContent = "";
      outcome.className = "outcome";
      notice.textContent = "";
      showSuggestions([]);
      input.value = m.title;
    },
    say(m) {
      // words can come after their task's result (another key, recovered later): shown still
      const late = m.request_id === endedId && m.request_id !== null;
      if (m.request_id !== requestId && !late) return;
      addLine(m.text, "say");
      read(m.text);
      if (!late) showQuestion(m.expects);
      if (m.route) showRoute(m.route);
    },
    phase(m) {
      if (m.request_id === requestId) phase.textContent = m.text;
    },
    result(m) {
      if (m.request_id !== requestId) return;
      endedId = requestId;
      requestId = null;
      showQuestion(null);
      phase.textContent = "";
      outcome.className = `outcome ${m.outcome}`;
      outcome.textContent = m.text;
      read(m.text);
      startReset(m.reset_after_s);
    },
    busy(m) {
      if (m.busy) notice.textContent = m.message;
      else if (notice.textContent === busyText) notice.textContent = m.message;
    },
    notice(m) { notice.textContent = m.message; },
    error(m) { notice.textContent = m.message; console.warn("kiosk:", m.message); },
  };
  const busyText = "The robot is busy with another visitor. Please wait a moment.";

  function handle(message) {
    const handler = handlers[message.type];
    if (handler) handler(message);
  }

  // --- the destination box and its suggestions -----------------------------------------------

  function showSuggestions(items) {
    list.textContent = "";
    for (const item of items) {
      const li = document.createElement("li");
      const button = document.createElement("button");
      button.type = "button";
      const title = document.createElement("span");
      title.className = "title";
      title.textContent = item.title;
      button.append(title);
      if (item.matched) {
        const aka = document.createElement("span");
        aka.className = "aka";
        aka.textContent = `“${item.matched}”`;
        button.append(aka);
      }
      button.addEventListener("click", () => pick(item));
      li.append(button);
      list.append(li);
    }
  }

  function pick(item) {
    picked = { name: item.name, title: item.title };
    input.value = item.title;
    showSuggestions([]);
    notice.textContent = "";
    $("ask").focus();
  }

  input.addEventListener("input", () => {
    if (picked && input.value.trim() !== picked.title) picked = null;
    seq += 1;
    send({ type: "suggest", text: input.value.slice(0, 200), seq });
  });

  input.addEventListener("keydown", (event) => {
    if (event.key === "ArrowDown") {
      const first = list.querySelector("button");
      if (first) { event.preventDefault(); first.focus(); }
    } else if (event.key === "Escape") {
      showSuggestions([]);
    }
  });

  list.addEventListener("keydown", (event) => {
    const buttons = [...list.querySelectorAll("button")];
    const i = buttons.indexOf(document.activeElement);
    if (i < 0) return;
    if (event.key === "ArrowDown" && i + 1 < buttons.length) { event.preventDefault(); buttons[i + 1].focus(); }
    if (event.key === "ArrowUp") { event.preventDefault(); (i > 0 ? buttons[i - 1] : input).focus(); }
    if (event.key === "Escape") { showSuggestions([]); input.focus(); }
  });

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    const text = input.value.trim().slice(0, 200);
    const destination = picked && picked.title === text ? picked.name : null;
    send({ type: "ask", text, destination });
  });

  // --- the robot's words and questions -------------------------------------------------------

  function addLine(text, kind) {
    const p = document.createElement("p");
    p.className = kind;
    p.textContent = text;
    log.append(p);
    log.scrollTop = log.scrollHeight;
  }

  // --- the route on the floor plan, and on the visitor's phone --------------------------------

  const route = $("route");
  function showRoute(links) {
    $("route-map").src = links.map_url;
    $("route-phone").href = links.page_url;
    const qr = $("route-qr");
    qr.hidden = !links.qr_url;
    if (links.qr_url) qr.src = links.qr_url; else qr.removeAttribute("src");
    route.hidden = false;
  }
  function hideRoute() {
    route.hidden = true;
    $("route-map").removeAttribute("src");
  }

  function showQuestion(kind) {
    for (const [name, group] of Object.entries(groups)) group.hidden = name !== kind;
    if (kind) groups[kind].querySelector("button").focus();
  }

  for (const button of document.querySelectorAll(".answer")) {
    button.addEventListener("click", () => {
      if (!requestId) return;
      if (send({ type: "answer", act: button.dataset.act })) {
        showQuestion(null);
        addLine(button.textContent, "you");
      }
    });
  }

  // --- reading aloud -------------------------------------------------------------------------

  function read(text) {
    if (!speaking || !canSpeak) return;
    const utterance = new SpeechSynthesisUtterance(text);
    utterance.lang = document.documentElement.lang || "en";
    window.speechSynthesis.speak(utterance);
  }

  if (!canSpeak) {
    speak.disabled = true;
    speak.textContent = "Read aloud (not available here)";
  }
  speak.addEventListener("click", () => {
    speaking = !speaking;
    speak.setAttribute("aria-pressed", String(speaking));
    if (!speaking && canSpeak) window.speechSynthesis.cancel();
  });

  // --- the next visitor ----------------------------------------------------------------------

  function cancelReset() {
    if (resetTimer !== null) clearInterval(resetTimer);
    resetTimer = null;
    resetLine.textContent = "";
  }

  function startReset(afterS) {
    cancelReset();
    const until = Date.now() + afterS * 1000;
    const tick = () => {
      const left = Math.ceil((until - Date.now()) / 1000);
      if (left <= 0) { cancelReset(); resetPage(); return; }
      resetLine.textContent = `Ready for the next visitor in ${left} s.`;
    };
    resetTimer = setInterval(tick, 250);
    tick();
  }

  function resetPage() {
    endedId = null;
    log.innerHTML = placeholder;
    hideRoute();
    outcome.textContent = "";
    outcome.className = "outcome";
    phase.textContent = "";
    notice.textContent = "";
    input.value = "";
    picked = null;
    showSuggestions([]);
    showQuestion(null);
    if (canSpeak) window.speechSynthesis.cancel();
    input.focus();
  }

  connect();
  input.focus();
})();
