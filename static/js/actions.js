// Small page behaviours without inline handlers (the Content-Security-Policy allows
// scripts from this server only): confirm before dangerous form posts, print buttons.
document.addEventListener("submit", (ev) => {
  const form = ev.target;
  if (form instanceof HTMLFormElement && form.dataset.confirm &&
      !window.confirm(form.dataset.confirm)) {
    ev.preventDefault();
  }
});
document.addEventListener("click", (ev) => {
  const button = ev.target instanceof Element ? ev.target.closest("[data-print]") : null;
  if (button) window.print();
});
