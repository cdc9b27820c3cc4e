/* Inside the 3D viewer (inlined before viser's client by app/api/routes/viewer.py), so
   that nothing covers the sphere on a phone, a tablet or in the result page's frame:
   - on a canvas narrower than 900 px the control panel starts minimised to its bar
     (one tap on "Expand panel" opens it; the user's later choice is left alone);
   - viser's "Software WebGL rendering detected" notice, which sits over the top of the
     canvas, is taken off it; in a frame the result page says it in a line under the
     view instead (static/js/viewer-embed.js). Every other notice (e.g. "WebGL
     unavailable") stays. */
(() => {
  'use strict';
  const COMPACT_PX = 900;
  const TITLE = 'Software WebGL rendering detected';
  let told = false;
  let folded = false;
  // The panel's own fold control: the floating window's minimise button, or on a
  // phone-wide canvas the handle bar of viser's bottom sheet.
  const foldControl = () => document.querySelector('[aria-label="Minimize panel"]') ||
    [...document.querySelectorAll('div')].find(
      (d) => d.style.cursor === 'pointer' && d.style.height === '3.5em');
  // Folded once the server's controls are in (earlier, the dock's first placement
  // would open it again).
  const controlsIn = () => [...document.querySelectorAll('button, p, strong')].some(
    (e) => /Save image|muscle model/.test(e.textContent || ''));
  const sweep = () => {
    if (!folded && controlsIn()) {
      folded = true;
      // the width now, not at this script's start (before viser's viewport tag is read)
      if (window.innerWidth < COMPACT_PX) {
        setTimeout(() => { const c = foldControl(); if (c) c.click(); }, 300);
      }
    }
    document.querySelectorAll('[role="alert"], .mantine-Notification-root').forEach((n) => {
      if (n.style.display === 'none' || !(n.textContent || '').includes(TITLE)) return;
      n.style.display = 'none';
      if (!told && window.parent !== window) {
        told = true;
        window.parent.postMessage({ type: 'hipstress:viewer-software' }, window.location.origin);
      }
    });
  };
  new MutationObserver(sweep).observe(document.documentElement, { childList: true, subtree: true });
})();
