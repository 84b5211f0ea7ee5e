// MathJax 3 for pymdownx.arithmatex (generic mode): only the spans and divs it marks are
// typeset; equation numbers are the paper's, given with \tag{n}. MathJax typesets each page
// at its startup; when Material swaps a page in place, the page is typeset again.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"]],
    displayMath: [["\\[", "\\]"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: ".*|",
    processHtmlClass: "arithmatex",
  },
};
if (typeof document$ !== "undefined") {
  document$.subscribe(() => {
    const mj = window.MathJax;
    if (!mj || !mj.startup || !mj.startup.promise) return; // not started yet: it will typeset
    mj.startup.promise.then(() => {
      if (mj.startup.output.clearCache) mj.startup.output.clearCache();
      mj.typesetClear();
      mj.texReset();
      return mj.typesetPromise();
    });
  });
}
