// New-analysis form: the side chosen mirrors the schematic (a left hip is drawn with the
// analysed hip on the left of the picture) and says which hip is analysed.
(function () {
  "use strict";
  function init() {
    var box = document.getElementById("schematic-box");
    var caption = document.getElementById("side-caption");
    if (!box || !caption) { return; }
    document.querySelectorAll('input[name="analysis_side"]').forEach(function (radio) {
      radio.addEventListener("change", function () {
        if (!radio.checked) { return; }
        box.setAttribute("data-side", radio.value);
        caption.textContent = caption.getAttribute(
          "data-" + (radio.value === "left" ? "left" : radio.value === "right" ? "right" : "none"));
      });
    });
  }
  if (document.readyState === "loading") { document.addEventListener("DOMContentLoaded", init); }
  else { init(); }
}());
