// smcbench site: sorting of tables by a column and the leaderboard's filters; nothing else.
// No network, no storage, no eval: it only reorders and hides rows that the page already has.
"use strict";

// the value a cell sorts by: its data-sort number when it has one, else its text
function sortValue(cell) {
  if (!cell) return { num: null, text: "" };
  const raw = cell.getAttribute("data-sort");
  const num = raw !== null && raw !== "" && !isNaN(Number(raw)) ? Number(raw) : null;
  return { num: num, text: (raw !== null && num === null ? raw : cell.textContent).trim() };
}

// numbers before text; a missing value (no number where numbers are) last in either direction
function compare(a, b, dir) {
  if (a.num !== null && b.num !== null) return dir * (a.num - b.num);
  if (a.num !== null) return -1;
  if (b.num !== null) return 1;
  return dir * a.text.localeCompare(b.text);
}

function sortTable(table, column, header) {
  const body = table.tBodies[0];
  if (!body) return;
  // first click: scores from high to low (text: A to Z); each further click reverses
  const current = header.getAttribute("aria-sort");
  const rows = Array.from(body.rows);
  const values = rows.map(function (row, i) {
    return { row: row, i: i, v: sortValue(row.cells[column]) };
  });
  const numeric = values.some(function (x) { return x.v.num !== null; });
  let dir;
  if (current === "descending") dir = 1;
  else if (current === "ascending") dir = -1;
  else dir = numeric ? -1 : 1;
  values.sort(function (a, b) { return compare(a.v, b.v, dir) || a.i - b.i; });
  table.querySelectorAll("thead th").forEach(function (th) { th.removeAttribute("aria-sort"); });
  header.setAttribute("aria-sort", dir === 1 ? "ascending" : "descending");
  values.forEach(function (x) { body.appendChild(x.row); });
}

function applyFilters() {
  const track = document.getElementById("filter-track");
  const refs = document.getElementById("filter-references");
  const want = track ? track.value : "";
  document.querySelectorAll("[data-track]").forEach(function (el) {
    const t = el.getAttribute("data-track");
    el.classList.toggle("hidden", want !== "" && t !== "" && t !== want);
  });
  const show = !refs || refs.checked;
  document.querySelectorAll('tr[data-reference="yes"]').forEach(function (tr) {
    tr.classList.toggle("hidden", !show);
  });
}

document.addEventListener("DOMContentLoaded", function () {
  document.querySelectorAll("table.sortable").forEach(function (table) {
    const heads = table.tHead ? table.tHead.rows[0].cells : [];
    Array.from(heads).forEach(function (th, column) {
      const button = th.querySelector("button.sort");
      if (button) button.addEventListener("click", function () { sortTable(table, column, th); });
    });
  });
  const form = document.getElementById("filters");
  if (form) {
    form.addEventListener("change", applyFilters);
    form.addEventListener("submit", function (e) { e.preventDefault(); });
    applyFilters();
  }
});
