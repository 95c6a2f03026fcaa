format: jb-book
root: intro
parts:
  - caption: The method
    chapters:
      - file: chapters/01_ilc
  - caption: About this companion
    chapters:
      - file: deviations
      - file: references
