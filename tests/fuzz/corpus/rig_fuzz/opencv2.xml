<?xml version="1.0"?>
<opencv_storage>
<mtx type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    4.9458094996996618e+02 0. 3.3135952489234211e+02 0.
    4.9875772046488999e+02 2.1893917221165106e+02 0. 0. 1.</data></mtx>
<dist type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    -3.6703794556052183e-01 2.0501885568660597e-01
    -8.6472015646200137e-04 1.4403931658435269e-04
    -7.2547690890607655e-02</data></dist>
</opencv_storage>
