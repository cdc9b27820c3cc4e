/* Result page: the static stress map covers the 3D viewer's frame until the viewer
   (static/js/viewer-ready.js, inside the frame) says it has drawn the sphere; then the
   live view is shown. Without that message (no WebGL) the static map stays. */
(() => {
  'use strict';
  const embed = document.getElementById('viewer-embed');
  const frame = document.getElementById('viewer-frame');
  if (!embed || !frame) return;
  window.addEventListener('message', (event) => {
    if (event.origin !== window.location.origin || event.source !== frame.contentWindow) return;
    if (event.data && event.data.type === 'hipstress:viewer-drawn') {
      embed.classList.add('viewer-ready');
    }
    // viser's software-WebGL notice, taken off the sphere (static/js/viewer-notice.js)
    const software = document.getElementById('viewer-software');
    if (software && event.data && event.data.type === 'hipstress:viewer-software') {
      software.hidden = false;
    }
  });
})();
