// pidm-bench site: sortable tables, no dependencies. Click a column header to sort the
// rows by it (ascending first), click again to reverse; aria-sort on the header and an
// arrow show the direction. A cell's key is the number it starts with, so "1.23 ± 0.4
// (2 failed)" sorts as 1.23, "[0.1, 0.2]" as 0.1, "p<0.001" as 0.001, "3 failed" and
// "3/60" as 3; "n.s." (not significant) sorts as p = 1, after every significant p. Cells
// without a number sort after the numbers, as text; empty cells, "—" and "n/a" sort last
// in either direction. The Python side (pidm_bench.render.formats.cell_number) reads cells
// the same way to bold the best value of a column.
(function () {
  "use strict";
  var NUMBER = /^[\s\[(]*(?:p\s*)?[<≤=~]?\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)/;
  var MISSING = ["", "—", "n/a"];
  var NOT_SIGNIFICANT = /^n\.s\./;

  function sortKey(text) {
    var t = text.trim();
    if (MISSING.indexOf(t) >= 0) return { kind: 2, value: 0 };
    if (NOT_SIGNIFICANT.test(t)) return { kind: 0, value: 1 };
    var m = NUMBER.exec(t);
    if (m) return { kind: 0, value: parseFloat(m[1]) };
    return { kind: 1, value: t.toLowerCase() };
  }

  function compare(a, b, sign) {
    if (a.key.kind !== b.key.kind) return a.key.kind - b.key.kind;  // numbers, text, missing
    if (a.key.kind === 2) return a.index - b.index;
    var c = a.key.kind === 0 ? a.key.value - b.key.value : a.key.value.localeCompare(b.key.value);
    return c !== 0 ? sign * c : a.index - b.index;  // stable
  }

  function sortBy(table, column, header) {
    var direction = header.getAttribute("aria-sort") === "ascending" ? "descending" : "ascending";
    var body = table.tBodies[0];
    var rows = Array.prototype.map.call(body.rows, function (row, index) {
      var cell = row.cells[column];
      return { row: row, index: index, key: sortKey(cell ? cell.textContent : "") };
    });
    var sign = direction === "ascending" ? 1 : -1;
    rows.sort(function (a, b) { return compare(a, b, sign); });
    rows.forEach(function (r) { body.appendChild(r.row); });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th) {
      th.setAttribute("aria-sort", th === header ? direction : "none");
    });
  }

  document.querySelectorAll("table.sortable").forEach(function (table) {
    if (!table.tHead || !table.tBodies.length) return;
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, column) {
      var button = th.querySelector("button");
      if (button) button.addEventListener("click", function () { sortBy(table, column, th); });
    });
  });
})();
