// New-analysis form: highlight the parameter of the focused field on the schematic
// radiograph, focus a field by clicking its dimension, and check ranges as you type
// (the server checks again and has the last word).
(function () {
  "use strict";
  function init() {
    var svg = document.getElementById("schematic");
    if (!svg) { return; }
    var caption = document.getElementById("schematic-caption");
    var dims = svg.querySelectorAll(".dim");
    function highlight(name, label) {
      dims.forEach(function (g) {
        var on = (g.getAttribute("data-field") || "").split(" ").indexOf(name) >= 0;
        g.classList.toggle("active", on);
      });
      if (caption && label) { caption.textContent = label; }
    }
    document.querySelectorAll("input[data-dim]").forEach(function (input) {
      var label = document.querySelector('label[for="' + input.id + '"]');
      var text = label ? label.textContent.replace(/\s+/g, " ").trim() : input.name;
      input.addEventListener("focus", function () { highlight(input.name, text); });
      input.addEventListener("change", function () { check(input, text); });
    });
    dims.forEach(function (g) {
      g.addEventListener("click", function () {
        var first = (g.getAttribute("data-field") || "").split(" ")[0];
        var input = document.getElementById(first);
        if (input) { input.focus(); }
      });
    });
  }
  function check(input, text) {
    var err = document.getElementById(input.name + "-error");
    if (!err) { return; }
    var raw = input.value.trim().replace(",", ".");
    var min = parseFloat(input.getAttribute("data-min"));
    var max = parseFloat(input.getAttribute("data-max"));
    var msg = "";
    if (raw !== "") {
      var v = Number(raw);
      if (!isFinite(v)) { msg = text + ": not a number"; }
      else if (v < min || v > max) { msg = text + " must be between " + min + " and " + max; }
    }
    err.textContent = msg;
    err.hidden = msg === "";
    if (msg) { input.setAttribute("aria-invalid", "true"); } else { input.removeAttribute("aria-invalid"); }
  }
  if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", init); }
  else { init(); }
}());
