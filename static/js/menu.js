// Collapsing main menu on narrow screens: the button shows and hides the navigation
// and the account form (CSS hides both below 700 px unless the header is open).
(function () {
  "use strict";
  var button = document.getElementById("menu-toggle");
  if (!button) return;
  var header = button.closest("header");
  button.addEventListener("click", function () {
    var open = header.classList.toggle("open");
    button.setAttribute("aria-expanded", open ? "true" : "false");
  });
})();
