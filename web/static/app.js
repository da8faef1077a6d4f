// slamboard's only script: sortable tables (best first on the first click), the deadline
// countdown, upload progress on the submit form, scrolling regions a keyboard can reach, and
// the self-updating pages' refresh (with a pause).
// Every page works without it (a running submission's page then refreshes itself through
// <noscript><meta http-equiv="refresh"></noscript>; a form posts as any form does).
"use strict";

function sortableTables() {
  for (const table of document.querySelectorAll("table.sortable")) {
    const body = table.tBodies[0];
    const heads = Array.from(table.querySelectorAll("th[data-sort][data-col]"));
    for (const th of heads) {
      const index = Number(th.dataset.col);
      th.tabIndex = 0;
      const sort = () => {
        // The first click puts the better values first (data-better), the next reverses.
        const current = th.getAttribute("aria-sort");
        const better = th.dataset.better === "desc" ? "descending" : "ascending";
        const next = current === better ? (better === "ascending" ? "descending" : "ascending") : better;
        const ascending = next === "ascending";
        heads.forEach((other) => other.removeAttribute("aria-sort"));
        th.setAttribute("aria-sort", next);
        const key = (row) => (row.cells[index] ? row.cells[index].dataset.value : "");
        const rows = Array.from(body.rows);
        rows.sort((a, b) => {
          let c;
          if (th.dataset.sort === "num") {
            const x = parseFloat(key(a));
            const y = parseFloat(key(b));
            // Missing values (NaN) go last in either direction.
            if (isNaN(x) || isNaN(y)) return isNaN(x) - isNaN(y);
            c = x - y;
          } else {
            c = String(key(a)).localeCompare(String(key(b)));
          }
          return ascending ? c : -c;
        });
        rows.forEach((r) => body.appendChild(r));
      };
      th.addEventListener("click", sort);
      th.addEventListener("keydown", (e) => {
        if (e.key === "Enter" || e.key === " ") {
          e.preventDefault();
          sort();
        }
      });
    }
  }
}

function countdowns() {
  const clocks = Array.from(document.querySelectorAll("[data-countdown]"));
  if (!clocks.length) return;
  const pad = (n) => String(n).padStart(2, "0");
  const tick = () => {
    for (const el of clocks) {
      const s = Math.max(0, Math.floor((Date.parse(el.dataset.countdown) - Date.now()) / 1000));
      const d = Math.floor(s / 86400);
      const hms = `${pad(Math.floor(s / 3600) % 24)}:${pad(Math.floor(s / 60) % 60)}:${pad(s % 60)}`;
      el.textContent = d > 0 ? `${d} d ${hms}` : hms;
    }
  };
  tick();
  setInterval(tick, 1000);
}

// A form with data-progress posts through XMLHttpRequest to show the upload's progress, then
// shows the page the server answers with (the submission's page, or the form with its error).
function uploadProgress() {
  for (const form of document.querySelectorAll("form[data-progress]")) {
    const bar = document.getElementById(form.dataset.progress);
    form.addEventListener("submit", (e) => {
      if (!window.FormData || !bar) return;
      e.preventDefault();
      const xhr = new XMLHttpRequest();
      xhr.open("POST", form.action);
      bar.hidden = false;
      const label = bar.querySelector("span");
      const meter = bar.querySelector("progress");
      xhr.upload.addEventListener("progress", (p) => {
        if (p.lengthComputable) {
          meter.max = p.total;
          meter.value = p.loaded;
          label.textContent = `Uploading: ${Math.round((100 * p.loaded) / p.total)}%`;
        }
      });
      xhr.upload.addEventListener("load", () => {
        label.textContent = "Uploaded; checking the files…";
      });
      xhr.addEventListener("load", () => {
        if (xhr.responseURL && xhr.responseURL !== form.action) {
          window.location.assign(xhr.responseURL);
        } else {
          document.open();
          document.write(xhr.responseText);
          document.close();
        }
      });
      xhr.addEventListener("error", () => {
        label.textContent = "The upload failed (connection lost); try again.";
      });
      for (const b of form.querySelectorAll("button")) b.disabled = true;
      xhr.send(new FormData(form));
    });
  }
}

// A table or figure wider than its box scrolls inside it: such a box is marked `scrolls` (the
// stylesheet then shows a hint), and becomes a named region a keyboard can focus and scroll
// (WCAG 2.1.1; axe's scrollable-region-focusable). Boxes that fit are left alone.
function scrollRegions() {
  const boxes = Array.from(document.querySelectorAll(".table-wrap, figure.f1, pre"));
  const mark = () => {
    for (const box of boxes) {
      const scrolls = box.scrollWidth > box.clientWidth + 1;
      box.classList.toggle("scrolls", scrolls);
      if (scrolls) {
        box.tabIndex = 0;
        box.setAttribute("role", "region");
        const named = box.querySelector("caption, figcaption, h2, h3");
        const label = named ? named.textContent.trim().slice(0, 80) : "";
        box.setAttribute("aria-label", label ? `${label} (scrolls sideways)` : "Scrolls sideways");
      } else {
        box.removeAttribute("tabindex");
        box.removeAttribute("role");
        box.removeAttribute("aria-label");
      }
    }
  };
  mark();
  window.addEventListener("resize", mark);
}

// A page that shows live progress (data-refresh="SECONDS" on <body>) reloads itself, unless
// the reader pauses it or is typing in one of its forms (WCAG 2.2.1: timing adjustable).
function liveRefresh() {
  const seconds = Number(document.body.dataset.refresh);
  if (!(seconds > 0)) return;
  const main = document.querySelector("main");
  const note = document.createElement("p");
  note.className = "muted live-note";
  note.id = "live-note";
  const text = document.createElement("span");
  text.textContent = `This page updates itself every ${seconds} s. `;
  const pause = document.createElement("button");
  pause.type = "button";
  pause.className = "link";
  pause.textContent = "Pause updates";
  note.append(text, pause);
  main.prepend(note);
  let paused = false;
  pause.addEventListener("click", () => {
    paused = !paused;
    text.textContent = paused ? "Updates paused. " : `This page updates itself every ${seconds} s. `;
    pause.textContent = paused ? "Resume updates" : "Pause updates";
  });
  setInterval(() => {
    const typing = document.activeElement && document.activeElement.closest("form");
    if (!paused && !typing) window.location.reload();
  }, seconds * 1000);
}

// A Markdown field (textarea[data-markdown]) gets a live preview below it, rendered by the
// server's own sanitiser (POST /admin/markdown-preview), so it shows what the published page
// will: the same allowed tags, the same dropped HTML. Without script the field is a textarea.
function markdownPreviews() {
  for (const field of document.querySelectorAll("textarea[data-markdown]")) {
    const box = document.createElement("div");
    box.className = "md-preview prose";
    box.id = `${field.id}-preview`;
    box.setAttribute("aria-live", "polite");
    box.setAttribute("aria-label", `Preview of ${field.labels.length ? field.labels[0].textContent.trim() : "the text"}`);
    field.after(box);
    let timer = null;
    let asked = 0;
    const render = async () => {
      const mine = ++asked;
      try {
        const r = await fetch("/admin/markdown-preview", {
          method: "POST",
          headers: { "Content-Type": "application/x-www-form-urlencoded" },
          body: new URLSearchParams({ text: field.value }),
        });
        if (mine !== asked) return;
        if (!r.ok) throw new Error(`the server answered ${r.status}`);
        const html = await r.text();
        box.innerHTML = html.trim() ? `<p class="md-preview-title">Preview</p>${html}` : "";
      } catch (e) {
        if (mine === asked) box.textContent = `No preview: ${e.message}`;
      }
    };
    field.addEventListener("input", () => {
      clearTimeout(timer);
      timer = setTimeout(render, 300);
    });
    render();
  }
}

document.addEventListener("DOMContentLoaded", () => {
  markdownPreviews();
  sortableTables();
  countdowns();
  uploadProgress();
  scrollRegions();
  liveRefresh();
});
