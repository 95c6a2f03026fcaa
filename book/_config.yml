# Jupyter Book 1.x (Sphinx). The book renders notebooks that papermill has
# already executed into book/chapters/; it never executes anything itself.
title: "VFILC, rebuilt in simulation"
author: the vfilc-book developers
copyright: "2026"
logo: ""
only_build_toc_files: true
# papermill's partial and failed notebooks beside the chapters are never pages
exclude_patterns: ["chapters/.*", "_build", "_generated", "**.ipynb_checkpoints"]

execute:
  execute_notebooks: "off"

bibtex_bibfiles:
  - references.bib

parse:
  myst_enable_extensions:
    - dollarmath
    - amsmath

html:
  # the browser asks every page for an icon; without one the console shows a 404
  favicon: _static/favicon.svg
  use_issues_button: false
  use_repository_button: false
  home_page_in_navbar: true

latex:
  latex_documents:
    targetname: vfilc-book.tex

sphinx:
  # vfilc.book.sphinxext: MathJax and every other script loaded once per page, and alt text
  # (the caption's first sentence) for every figure
  extra_extensions:
    - vfilc.book.sphinxext
  config:
    # Markdown that code cells print (tables, $K_p$) is MyST, as the text cells are;
    # myst-nb's default would render it as CommonMark and leave pipes and dollars.
    nb_render_markdown_format: myst
    # What a chapter writes to stderr (progress bars, warnings) stays out of the book;
    # `vfilc.book.reproduce` prints it on the console instead.
    nb_output_stderr: remove
    bibtex_reference_style: author_year
    nitpicky: true
    html_show_copyright: false
    # html_static_path is _static, which Jupyter Book adds itself (naming it here too listed
    # every file twice). MathJax is served from the book itself (copied into _static/mathjax
    # by vfilc.book.reproduce), so the formulas render offline too; mathjax_path loads it once.
    mathjax_path: mathjax/tex-mml-chtml.js
