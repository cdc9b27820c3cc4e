// Batch page: upload with a progress bar (large files take a while to send), then show
// the server's page. Without JavaScript the form posts normally.
(function () {
  "use strict";
  var form = document.getElementById("batch-form");
  if (!form || !window.XMLHttpRequest || !window.FormData) return;
  var box = document.getElementById("batch-progress");
  var bar = document.getElementById("batch-progress-bar");
  var text = document.getElementById("batch-progress-text");
  form.addEventListener("submit", function (ev) {
    ev.preventDefault();
    var xhr = new XMLHttpRequest();
    xhr.open("POST", form.action);
    box.hidden = false;
    xhr.upload.onprogress = function (e) {
      if (e.lengthComputable) {
        bar.value = Math.round(100 * e.loaded / e.total);
        text.textContent = "uploading " + bar.value + " %";
      }
    };
    xhr.upload.onload = function () {
      bar.removeAttribute("value");  // indeterminate while the server computes
      text.textContent = "analysing the rows, computing the statistics and figures…";
    };
    xhr.onload = function () {
      document.open();
      document.write(xhr.responseText);
      document.close();
      window.history.replaceState(null, "", "/batch");
    };
    xhr.onerror = function () {
      text.textContent = "the upload failed; check the connection and try again";
    };
    xhr.send(new FormData(form));
  });
})();
