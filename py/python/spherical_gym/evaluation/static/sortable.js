// Sortable tables of the leaderboard page (vanilla JS, no dependencies, works from file://).
// Every <table class="sortable"> gets clickable column headers: a click sorts the body rows by
// that column, ascending, and a second click on the same header reverses the order. A cell's
// sort key is its data-value attribute when it has one (a number; "" for a missing value, which
// always sorts last), otherwise its text, compared with numbers inside it read as numbers.
"use strict";
(function () {
  function sortKey(cell) {
    var value = cell.getAttribute("data-value");
    if (value === null) {
      return cell.textContent.trim();
    }
    return value === "" ? null : Number(value);
  }

  function compare(a, b) {
    if (typeof a === "number" && typeof b === "number") {
      return a - b;
    }
    return String(a).localeCompare(String(b), undefined, { numeric: true });
  }

  function sortTable(table, header, column) {
    var body = table.tBodies[0];
    var ascending = header.getAttribute("aria-sort") !== "ascending";
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (r1, r2) {
      var a = sortKey(r1.cells[column]);
      var b = sortKey(r2.cells[column]);
      if (a === null || b === null) {
        return a === b ? 0 : a === null ? 1 : -1;
      }
      return ascending ? compare(a, b) : compare(b, a);
    });
    rows.forEach(function (row) {
      body.appendChild(row);
    });
    Array.prototype.forEach.call(header.parentNode.cells, function (th) {
      th.removeAttribute("aria-sort");
    });
    header.setAttribute("aria-sort", ascending ? "ascending" : "descending");
  }

  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (header, column) {
      var button = header.querySelector("button");
      if (button) {
        button.addEventListener("click", function () {
          sortTable(table, header, column);
        });
      }
    });
  });
})();
