// The interactive API viewer of /api/docs: reads /api/openapi.json and renders each
// operation with a "Try it" form that sends the request from this page.
"use strict";

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  for (const c of children) e.append(c);
  return e;
}

async function tryIt(method, path, op, form, out) {
  let url = path;
  for (const p of op.parameters || []) {
    const v = form.querySelector(`[name="param-${p.name}"]`).value;
    url = url.replace(`{${p.name}}`, encodeURIComponent(v));
  }
  const query = form.querySelector("[name=query]").value.trim();
  if (query) url += (query.startsWith("?") ? "" : "?") + query;
  const headers = {};
  const token = document.getElementById("docs-token").value.trim();
  if (token) headers.Authorization = `Bearer ${token}`;
  let body;
  const content = op.requestBody ? Object.keys(op.requestBody.content)[0] : null;
  if (content === "application/json") {
    headers["Content-Type"] = "application/json";
    body = form.querySelector("[name=body]").value || "{}";
  } else if (content === "multipart/form-data") {
    body = new FormData();
    for (const f of form.querySelector("[name=files]").files) body.append("file", f, f.name);
    for (const line of form.querySelector("[name=fields]").value.split("\n")) {
      const i = line.indexOf("=");
      if (i > 0) body.append(line.slice(0, i).trim(), line.slice(i + 1).trim());
    }
  }
  out.textContent = "…";
  try {
    const resp = await fetch(url, { method: method.toUpperCase(), headers, body });
    const text = await resp.text();
    out.textContent = `${resp.status} ${resp.statusText}\n\n${text}`;
  } catch (e) {
    out.textContent = String(e);
  }
}

document.addEventListener("DOMContentLoaded", async () => {
  const root = document.getElementById("docs");
  const doc = await (await fetch("/api/openapi.json")).json();
  root.textContent = "";
  const byTag = {};
  for (const [path, ops] of Object.entries(doc.paths)) {
    for (const [method, op] of Object.entries(ops)) {
      (byTag[op.tags[0]] = byTag[op.tags[0]] || []).push([method, path, op]);
    }
  }
  for (const [tag, ops] of Object.entries(byTag)) {
    const section = el("section", { "aria-label": tag }, el("h2", {}, tag));
    for (const [method, path, op] of ops) {
      const form = el("form", { class: "form" });
      for (const p of op.parameters || []) {
        const id = `${op.operationId}-${p.name}`;
        form.append(el("label", { for: id }, p.name), el("input", { id, name: `param-${p.name}`, required: "" }));
      }
      const qid = `${op.operationId}-query`;
      form.append(el("label", { for: qid }, "query string"), el("input", { id: qid, name: "query", placeholder: "format=csv" }));
      const content = op.requestBody ? Object.keys(op.requestBody.content)[0] : null;
      if (content === "application/json") {
        const bid = `${op.operationId}-body`;
        form.append(el("label", { for: bid }, "JSON body"), el("textarea", { id: bid, name: "body" }));
      } else if (content === "multipart/form-data") {
        const fid = `${op.operationId}-files`;
        const tid = `${op.operationId}-fields`;
        form.append(el("label", { for: fid }, "files"), el("input", { id: fid, name: "files", type: "file", multiple: "" }));
        form.append(el("label", { for: tid }, "fields, one name=value a line"), el("textarea", { id: tid, name: "fields" }));
      }
      const out = el("pre", { class: "docs-output", "aria-live": "polite" });
      form.append(el("button", { type: "submit" }, "Try it"));
      form.addEventListener("submit", (e) => {
        e.preventDefault();
        tryIt(method, path, op, form, out);
      });
      const details = el("details", { class: "operation" },
        el("summary", {}, el("code", {}, `${method.toUpperCase()} ${path}`), ` ${op.summary} `, el("span", { class: "muted" }, `(${op["x-slamboard-who"]})`)),
        form, out);
      section.append(details);
    }
    root.append(section);
  }
});
