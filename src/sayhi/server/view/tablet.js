// The visitor's tablet: polls the station's current dialogue every 0.5 s and draws it.
// Text goes in with textContent only; with no session running (or no answer) nothing is shown.
"use strict";
(function () {
  const TEXT = {
    de: {title: "Unser Gespräch", toggle: "English", robot: "Mira", user: "Sie",
         idle: "Hallo! Ich bin Mira. Drücken Sie den Knopf, dann sehen Sie hier, was wir sagen.",
         locked: "Dieses Tablet ist nicht freigeschaltet.",
         offline: "Keine Verbindung – ich versuche es weiter."},
    en: {title: "Our conversation", toggle: "Deutsch", robot: "Mira", user: "You",
         idle: "Hello! I am Mira. Press the button and you will see here what we say.",
         locked: "This tablet is not enabled.",
         offline: "No connection – trying again."},
  };
  const POLL_MS = 500;
  const station = decodeURIComponent(location.pathname.split("/")[2] || "");
  // Read at every poll: the operator may paste a new token into the address.
  const token = () => new URLSearchParams(location.hash.slice(1)).get("token")
    || new URLSearchParams(location.search).get("token") || "";
  const list = document.getElementById("dialogue");
  const problem = document.getElementById("problem");
  let chosen = null;   // the language the visitor picked with the button, until the session ends
  let spoken = null;   // the visitor's language, from the transcription
  let drawn = "";      // what the list shows now, to redraw only on a change
  let turns = [];
  let active = false;  // a session was running at the last answer

  function language() { return chosen || (spoken === "en" ? "en" : "de"); }

  function labels() {
    const t = TEXT[language()];
    document.documentElement.lang = language();
    document.getElementById("title").textContent = t.title;
    document.getElementById("idle").textContent = t.idle;
    const button = document.getElementById("language");
    button.textContent = t.toggle;
    button.lang = language() === "de" ? "en" : "de";
    for (const who of list.querySelectorAll(".who")) {
      who.textContent = t[who.parentElement.dataset.speaker] || "";
    }
  }

  function turn(u) {
    const item = document.createElement("li");
    item.className = `turn ${u.speaker === "user" ? "user" : "robot"}`;
    item.dataset.seq = String(u.seq);
    item.dataset.speaker = u.speaker === "user" ? "user" : "robot";
    const who = document.createElement("span");
    who.className = "who";
    const said = document.createElement("span");
    said.className = "text";
    said.textContent = u.text;
    item.append(who, said);
    return item;
  }

  function show(state, utterances, message) {
    document.body.dataset.state = state;
    problem.hidden = !message;
    problem.textContent = message || "";
    const key = JSON.stringify(utterances.map((u) => [u.seq, u.speaker, u.text]));
    const changed = key !== drawn;
    if (changed) {
      drawn = key;
      turns = utterances;
      list.replaceChildren(...utterances.map(turn));
    }
    labels();
    if (changed) {  // after the labels: they add to the height
      list.parentElement.scrollTop = list.parentElement.scrollHeight;  // the newest in view
    }
  }

  function clear(state, message) {
    if (active) {  // the session is over: its visitor's language choice goes with it
      chosen = null;
      spoken = null;
    }
    active = false;
    show(state, [], message);
  }

  async function poll() {
    try {
      const answer = await fetch(`/tablet/${encodeURIComponent(station)}/dialogue`,
        {headers: {"X-Tablet-Token": token()}, cache: "no-store"});
      if (answer.status === 401 || answer.status === 403) {
        clear("locked", TEXT[language()].locked);
      } else if (!answer.ok) {
        clear("idle", TEXT[language()].offline);
      } else {
        const data = await answer.json();
        if (!data.active) {
          clear("idle", "");
        } else {
          active = true;
          spoken = data.language || spoken;
          show(data.utterances.length ? "dialogue" : "idle", data.utterances, "");
        }
      }
    } catch (error) {
      clear("idle", TEXT[language()].offline);  // nothing stays on screen without the server
    } finally {
      setTimeout(poll, POLL_MS);
    }
  }

  document.getElementById("language").addEventListener("click", () => {
    chosen = language() === "de" ? "en" : "de";
    labels();
  });
  window.sayhiTablet = {turns: () => turns};
  labels();
  poll();
})();
