format: jb-book
root: intro
parts:
  - caption: The method
    chapters:
      - file: chapters/01_ilc
  - caption: The robot
    chapters:
      - file: chapters/02_robot_control
  - caption: About this companion
    chapters:
      - file: deviations
      - file: references
