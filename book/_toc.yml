format: jb-book
root: intro
parts:
  - caption: The method
    chapters:
      - file: chapters/01_ilc
  - caption: The robot
    chapters:
      - file: chapters/02_robot_control
      - file: chapters/03_demonstrations
  - caption: About this companion
    chapters:
      - file: deviations
      - file: reproducibility
      - file: references
