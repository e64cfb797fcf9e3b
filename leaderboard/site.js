// pidm-bench site: sortable tables and filters, no dependencies. Click a column header to sort the
// rows by it (ascending first), click again to reverse; aria-sort on the header and an
// arrow show the direction. A cell's key is the number it starts with, so "1.23 ± 0.4
// (2 failed)" sorts as 1.23, "[0.1, 0.2]" as 0.1, "p<0.001" as 0.001, "3 failed" and
// "3/60" as 3; "n.s." (not significant) sorts as p = 1, after every significant p. Cells
// without a number sort after the numbers, as text; empty cells, "—" and "n/a" sort last
// in either direction. The Python side (pidm_bench.render.formats.cell_number) reads cells
// the same way to bold the best value of a column.
//
// Filters: where a table's rows or columns carry data-oracle, data-learned, data-system or
// data-split (pidm_bench.render.formats.HtmlTable row_data / column_data), a form on top of
// the page hides the oracles, keeps the learned methods only, or one system or split. A
// row (or column) without the attribute a filter reads is never hidden by it.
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

  function values(attr) {
    var seen = [];
    document.querySelectorAll("[data-" + attr + "]").forEach(function (e) {
      var v = e.getAttribute("data-" + attr);
      if (seen.indexOf(v) < 0) seen.push(v);
    });
    return seen;
  }

  function choice(form, label, name, options) {
    var wrap = document.createElement("label");
    wrap.textContent = label + " ";
    var select = document.createElement("select");
    select.name = name;
    ["all"].concat(options).forEach(function (v) {
      var o = document.createElement("option");
      o.value = v === "all" ? "" : v;
      o.textContent = v;
      select.appendChild(o);
    });
    wrap.appendChild(select);
    form.appendChild(wrap);
  }

  function box(form, label, name) {
    var wrap = document.createElement("label");
    var input = document.createElement("input");
    input.type = "checkbox";
    input.name = name;
    wrap.appendChild(input);
    wrap.appendChild(document.createTextNode(" " + label));
    form.appendChild(wrap);
  }

  function filters() {
    var rows = document.querySelectorAll("tbody tr");
    var oracles = document.querySelectorAll('tr[data-oracle="1"]').length;
    var learned = document.querySelectorAll("tr[data-learned]").length;
    var systems = values("system"), splits = values("split");
    if (!oracles && !learned && systems.length < 2 && splits.length < 2) return;
    var form = document.createElement("form");
    form.className = "filters";
    form.setAttribute("aria-label", "filter the tables");
    form.appendChild(document.createTextNode("Show: "));
    if (oracles) box(form, "hide the oracles (†)", "hide-oracles");
    if (learned) box(form, "learned methods only", "learned");
    if (systems.length > 1) choice(form, "system", "system", systems);
    if (splits.length > 1) choice(form, "split", "split", splits);
    var count = document.createElement("output");
    form.appendChild(count);
    form.addEventListener("submit", function (e) { e.preventDefault(); });

    function apply() {
      var hideOracles = form.elements["hide-oracles"] && form.elements["hide-oracles"].checked;
      var learnedOnly = form.elements.learned && form.elements.learned.checked;
      var system = form.elements.system ? form.elements.system.value : "";
      var split = form.elements.split ? form.elements.split.value : "";
      function other(e, attr, wanted) {
        var v = e.getAttribute("data-" + attr);
        return Boolean(wanted) && v !== null && v !== wanted;
      }
      var shown = 0;
      rows.forEach(function (tr) {
        var hide = (hideOracles && tr.getAttribute("data-oracle") === "1") ||
          (learnedOnly && tr.getAttribute("data-learned") === "0") ||
          other(tr, "system", system) || other(tr, "split", split);
        tr.hidden = hide;
        if (!hide) shown += 1;
      });
      document.querySelectorAll("thead th[data-system], thead th[data-split], td[data-system], td[data-split]")
        .forEach(function (cell) { cell.hidden = other(cell, "system", system) || other(cell, "split", split); });
      // a table left with no row shows as such: its box is hidden, its section's heading stays
      document.querySelectorAll(".table-scroll").forEach(function (box) {
        var body = box.querySelectorAll("tbody tr");
        box.hidden = body.length > 0 && Array.prototype.every.call(body, function (tr) { return tr.hidden; });
      });
      count.value = shown + " of " + rows.length + " rows shown";
    }
    form.addEventListener("change", apply);
    // before the first table it filters, so that what the page opens with stays on top
    var first = document.querySelector(
      "tr[data-oracle], tr[data-learned], tr[data-system], tr[data-split], th[data-system], th[data-split]");
    var place = first.closest(".table-scroll") || first.closest("table");
    place.parentNode.insertBefore(form, place);
    apply();
  }

  filters();
})();
