# Bench arm of Feetech STS3215 servos (the SO-100 arm's servo) on a USB bus adapter;
# drop-start is a "DROP" line from the test box, the holder opens on a GPIO pulse.
extends: parts/robot.yaml
name: lab-feetech
calibration: calib/rack-stereo.yaml

cameras:
  - {name: left, type: v4l2, device: /dev/video0, width: 640, height: 480, fps: 60}
  - {name: right, type: v4l2, device: /dev/video2, width: 640, height: 480, fps: 60}

actuator:
  type: feetech
  port: /dev/ttyACM0
  baud: 1000000
  series: sts
  model: 777
  joints:
    - {joint: yaw, id: 1}
    - {joint: shoulder, id: 2, direction: -1}
    - {joint: elbow, id: 3, zero_offset: 0.1}

triggers:
  drop_start: {type: serial, port: /dev/ttyUSB1, baud: 115200, mode: line, pattern: "^DROP\\b"}
holder: {type: gpio, chip: /dev/gpiochip0, line: 22, mode: pulse, pulse: 0.1}
