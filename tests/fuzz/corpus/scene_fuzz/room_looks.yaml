rig: {ring: {cameras: 2, width: 64, height: 48}}
room: {size: [8, 8, 3], look: wood_white, floor: {pattern: carpet, colour: [0.2, 0.3, 0.4], scale_m: 0.7, variation: 0.2}, walls: {pattern: tiles}, posters_m: 0.9}
