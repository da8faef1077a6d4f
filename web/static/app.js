// slamboard's only script: sortable tables. Every page works without it (a running
// submission's page refreshes itself through <meta http-equiv="refresh">).
"use strict";

document.addEventListener("DOMContentLoaded", () => {
  for (const table of document.querySelectorAll("table.sortable")) {
    const body = table.tBodies[0];
    const heads = Array.from(table.querySelectorAll("th[data-sort][data-col]"));
    for (const th of heads) {
      const index = Number(th.dataset.col);
      th.tabIndex = 0;
      const sort = () => {
        const ascending = th.getAttribute("aria-sort") !== "ascending";
        heads.forEach((other) => other.removeAttribute("aria-sort"));
        th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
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
});
