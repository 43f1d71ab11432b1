# Bench arm of DYNAMIXEL X-series servos (XL430-W250) on a U2D2 adapter; triggers by serial:
# drop-start when the test box pulls CTS active, holder-release confirmed by a 'R' byte.
extends: parts/robot.yaml
name: lab-dynamixel
calibration: calib/rack-stereo.yaml

cameras:
  - {name: left, type: v4l2, device: 0, width: 640, height: 480, fps: 60}
  - {name: right, type: v4l2, device: 2, width: 640, height: 480, fps: 60}

actuator:
  type: dynamixel
  port: /dev/ttyUSB0
  baud: 1000000
  protocol: 2.0
  model: 1060            # XL430-W250 (1030 would be an XM430-W210)
  operating_mode: position
  profile_velocity: 3.0
  profile_acceleration: 20.0
  joints:
    - {joint: yaw, id: 1}
    - {joint: shoulder, id: 2}
    - {joint: elbow, id: 3, direction: -1}

triggers:
  drop_start: {type: serial, port: /dev/ttyUSB1, mode: modem, modem_line: CTS}
  holder_release: {type: serial, port: /dev/ttyUSB2, mode: byte, pattern: R}
holder: {type: none}

realtime: {sched_fifo_priority: 50, mlockall: true}
