// Sliders of /research/nomograms: fetch the reading path, fill the table, redraw the
// charts the path crosses (J1, the J2-J6 chart of C, the J7-J9 chart of the angle).
(function () {
  "use strict";
  var form = document.getElementById("nomogram-sliders");
  if (!form) { return; }
  var timer = null;
  function query() {
    var q = new URLSearchParams();
    form.querySelectorAll("input[type=range]").forEach(function (el) {
      q.set(el.name, el.value);
      var out = document.getElementById("o-" + el.name);
      if (out) { out.textContent = el.value; }
    });
    return q.toString();
  }
  function fill(row, values, digits) {
    document.querySelectorAll("#nomogram-reading tr[data-row=" + row + "] td[data-k]")
      .forEach(function (td) { td.textContent = values[td.dataset.k].toFixed(digits[td.dataset.k]); });
  }
  function update() {
    var q = query();
    fetch("/research/nomograms/reading.json?" + q, {credentials: "same-origin"})
      .then(function (r) { return r.json(); })
      .then(function (d) {
        if (d.error) { document.getElementById("nomogram-difference").textContent = d.error.message; return; }
        var digits = {R_bw: 2, theta_R_deg: 1, pmax_mpa: 2};
        fill("nomogram", d.nomogram, digits);
        fill("direct", d.direct, digits);
        fill("nearest", d.nearest, digits);
        document.getElementById("nomogram-difference").textContent =
          "Relative difference of the nomogram p_max: " + (100 * d.relative_difference).toFixed(1) + " %";
        document.querySelectorAll("figure.nomogram img").forEach(function (img) {
          img.src = "/research/nomograms/" + img.dataset.chart + ".svg?" + q;
        });
      });
  }
  form.addEventListener("input", function () {
    clearTimeout(timer);
    timer = setTimeout(update, 300);
  });
})();
