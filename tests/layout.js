// The layout check of the browser tests: what a person sees of the current page at the
// window's width. Run as a WebDriver script body; returns a list of problems (empty: none).
//
// - the document never scrolls sideways (a wide table scrolls inside its own region);
// - every visible input, select, textarea and button is at least 8 characters wide (the
//   width of "0" in its own font) and shows its whole label (but the icon buttons of the
//   vendored Swagger UI on /api/docs);
// - no visible text box overlaps another (SVG labels and ticks included), after clipping each
//   to the regions that scroll or clip it;
// - a box that scrolls sideways says so and takes the keyboard's focus, and one that fits
//   does not say so;
// - no table header is empty.
const problems = [];
const name = (el) => {
  let s = el.tagName.toLowerCase();
  if (el.id) s += '#' + el.id;
  else if (el.getAttribute('name')) s += `[name=${el.getAttribute('name')}]`;
  else if (typeof el.className === 'string' && el.className.trim()) s += '.' + el.className.trim().split(/\s+/).join('.');
  const text = (el.innerText || el.textContent || '').trim().replace(/\s+/g, ' ').slice(0, 30);
  return text ? `${s} "${text}"` : s;
};
// Inside a closed <details> only its summary is drawn (Chrome still answers boxes for the rest).
const folded = (el) => {
  for (let d = el.closest('details:not([open])'); d; d = d.parentElement && d.parentElement.closest('details:not([open])')) {
    const summary = d.querySelector(':scope > summary');
    if (!summary || !summary.contains(el)) return true;
  }
  return false;
};
const shown = (el) => {
  if (folded(el)) return false;
  const r = el.getBoundingClientRect();
  if (r.width === 0 || r.height === 0) return false;
  const s = getComputedStyle(el);
  return s.visibility !== 'hidden' && s.display !== 'none' && Number(s.opacity) > 0;
};
// The rectangle of `el`'s ancestors that clip what it draws (scrolling or hidden overflow).
const clipOf = (el) => {
  let clip = { left: -Infinity, top: -Infinity, right: Infinity, bottom: Infinity };
  for (let a = el.parentElement; a && a !== document.body && a !== document.documentElement; a = a.parentElement) {
    const s = getComputedStyle(a);
    if (s.overflowX !== 'visible' || s.overflowY !== 'visible') {
      const r = a.getBoundingClientRect();
      clip = {
        left: Math.max(clip.left, r.left), top: Math.max(clip.top, r.top),
        right: Math.min(clip.right, r.right), bottom: Math.min(clip.bottom, r.bottom),
      };
    }
  }
  return clip;
};
const clipped = (r, c) => ({
  left: Math.max(r.left, c.left), top: Math.max(r.top, c.top),
  right: Math.min(r.right, c.right), bottom: Math.min(r.bottom, c.bottom),
});

// 1. No sideways scroll of the document.
const vw = document.documentElement.clientWidth;
const sw = Math.max(document.documentElement.scrollWidth, document.body.scrollWidth);
if (sw > vw + 1) {
  const wide = [];
  for (const el of document.body.querySelectorAll('*')) {
    const r = el.getBoundingClientRect();
    if (r.right > vw + 1 && r.width > 0) {
      const c = clipOf(el);
      if (c.right > vw + 1) wide.push(`${name(el)} (${Math.round(r.left)}..${Math.round(r.right)} px)`);
    }
  }
  problems.push(`the page is ${sw} px wide in a ${vw} px window: ${wide.slice(-3).join('; ')}`);
}

// 2. Controls wide enough to read.
const canvas = document.createElement('canvas').getContext('2d');
for (const el of document.querySelectorAll('input, select, textarea, button')) {
  const type = (el.getAttribute('type') || '').toLowerCase();
  if (el.tagName === 'INPUT' && ['hidden', 'checkbox', 'radio'].includes(type)) continue;
  // The vendored Swagger UI draws its own icon buttons.
  if (!shown(el) || el.closest('#swagger-ui')) continue;
  const s = getComputedStyle(el);
  canvas.font = `${s.fontStyle} ${s.fontWeight} ${s.fontSize} ${s.fontFamily}`;
  const ch = canvas.measureText('0').width;
  const w = el.getBoundingClientRect().width;
  if (w + 0.5 < 8 * ch) {
    problems.push(`${name(el)} is ${Math.round(w)} px wide, less than 8 characters (${Math.round(8 * ch)} px)`);
  }
  if (el.tagName === 'BUTTON' && el.scrollWidth > el.clientWidth + 1) {
    problems.push(`${name(el)} cuts its label (${el.scrollWidth} px in ${el.clientWidth})`);
  }
}

// 3. No text over other text.
const boxes = [];
const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
const svgTexts = new Set();
for (let n = walker.nextNode(); n; n = walker.nextNode()) {
  if (!n.textContent.trim()) continue;
  const el = n.parentElement;
  if (!el || !shown(el) || el.closest('script, style, noscript, title, .skip')) continue;
  const svgText = el.closest('svg text');
  if (svgText) {
    if (svgTexts.has(svgText)) continue;
    svgTexts.add(svgText);
    boxes.push({ el: svgText, r: clipped(svgText.getBoundingClientRect(), clipOf(svgText)) });
    continue;
  }
  const c = clipOf(el);
  const range = document.createRange();
  range.selectNodeContents(n);
  for (const r of range.getClientRects()) {
    if (r.width > 0 && r.height > 0) boxes.push({ el, r: clipped(r, c) });
  }
}
const live = boxes.filter((b) => b.r.right - b.r.left > 0.5 && b.r.bottom - b.r.top > 0.5);
live.sort((a, b) => a.r.top - b.r.top);
const overlaps = [];
for (let i = 0; i < live.length; i++) {
  const a = live[i];
  for (let j = i + 1; j < live.length && live[j].r.top < a.r.bottom; j++) {
    const b = live[j];
    if (a.el === b.el || a.el.contains(b.el) || b.el.contains(a.el)) continue;
    const w = Math.min(a.r.right, b.r.right) - Math.max(a.r.left, b.r.left);
    const h = Math.min(a.r.bottom, b.r.bottom) - Math.max(a.r.top, b.r.top);
    const lower = Math.min(a.r.bottom - a.r.top, b.r.bottom - b.r.top);
    if (w > 2 && h > Math.max(2, lower / 4)) overlaps.push(`${name(a.el)} overlaps ${name(b.el)}`);
  }
}
if (overlaps.length) problems.push(`text over text: ${overlaps.slice(0, 3).join('; ')}${overlaps.length > 3 ? ` (and ${overlaps.length - 3} more)` : ''}`);
// 4. A box says "scroll sideways" exactly when it scrolls sideways, and one that does can be
//    reached by keyboard (app.js marks such boxes `scrolls`, with a tab stop).
for (const box of document.querySelectorAll('.table-wrap, figure.f1, pre')) {
  if (!shown(box)) continue;
  const scrolls = box.scrollWidth > box.clientWidth + 1;
  const hinted = box.classList.contains('scrolls');
  if (scrolls && !hinted) problems.push(`${name(box)} scrolls sideways with no hint`);
  if (!scrolls && hinted) problems.push(`${name(box)} says it scrolls but fits`);
  if (scrolls && box.tabIndex < 0) problems.push(`${name(box)} scrolls but a keyboard cannot reach it`);
}

// 5. Every table header says what its column holds.
for (const th of document.querySelectorAll('th')) {
  if (shown(th) && !th.textContent.trim() && !th.querySelector('img[alt], svg title')) {
    problems.push(`an empty table header in ${name(th.closest('table'))}`);
  }
}
return JSON.stringify(problems);
