/* Inside the 3D viewer's frame on the result page (inlined before viser's client by
   app/api/routes/viewer.py): tells the page once the stress sphere is on the canvas,
   so that it swaps its static map for the live view (static/js/viewer-embed.js).

   "On the canvas" is read from the pixels: the WebGL drawing buffer is kept
   (preserveDrawingBuffer) so that a block of pixels in the canvas middle, where the
   initial camera puts the sphere, can be read between frames; when most of it is
   strongly coloured (the colour map or the red necrotic cap, not the white or grey background)
   the sphere is drawn. Only in a frame: a viewer window of its own is left alone. */
(() => {
  'use strict';
  if (window.parent === window) return;
  let gl = null;
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, attrs) {
    if (type === 'webgl' || type === 'webgl2') {
      attrs = Object.assign({}, attrs || {}, { preserveDrawingBuffer: true });
      const context = getContext.call(this, type, attrs);
      if (context && (!gl || this.width * this.height >= gl.canvas.width * gl.canvas.height)) {
        gl = context;
      }
      return context;
    }
    return getContext.call(this, type, attrs);
  };
  const drawn = () => {
    if (!gl || gl.isContextLost()) return false;
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    if (w < 50 || h < 50) return false;
    // the middle 15 % of the height, read in one call from the kept drawing buffer
    // (the default framebuffer; whatever three.js had bound is restored)
    const s = Math.max(8, Math.round(0.15 * h));
    const block = new Uint8Array(s * s * 4);
    const bound = gl.getParameter(gl.FRAMEBUFFER_BINDING);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.readPixels(Math.round((w - s) / 2), Math.round((h - s) / 2), s, s, gl.RGBA,
                  gl.UNSIGNED_BYTE, block);
    gl.bindFramebuffer(gl.FRAMEBUFFER, bound);
    let n = 0, total = 0;
    for (let k = 0; k < block.length; k += 4 * 7) {  // every 7th pixel is plenty
      const mx = Math.max(block[k], block[k + 1], block[k + 2]);
      const mn = Math.min(block[k], block[k + 1], block[k + 2]);
      if (mx > 50 && (mx - mn) / mx > 0.35) n += 1;
      total += 1;
    }
    return n > 0.5 * total;
  };
  const poll = () => {
    if (drawn()) {
      window.parent.postMessage({ type: 'hipstress:viewer-drawn' }, window.location.origin);
    } else {
      setTimeout(poll, 100);
    }
  };
  setTimeout(poll, 100);
})();
