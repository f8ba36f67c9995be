"""Input devices (joystick, keyboard, mouse) and the motion stream and bridge."""
