function samples = pd_raw_tcp(host, port, n_y, head, frame, byte_order, kp, kd)
% PD_RAW_TCP  A PD controller as a MATLAB / GNU Octave script, for a plant served over raw+tcp://
%
%   plant-server serve scenarios/pd.toml --endpoint raw+tcp://127.0.0.1:7448
%   plant-server describe scenarios/pd.toml        % n_y, the 1-based indices, the byte order
%   octave --eval "pkg load instrument-control; addpath('examples/matlab'); pd_raw_tcp('127.0.0.1', 7448, 16, 11, 9)"
%
% (in MATLAB: pd_raw_tcp('127.0.0.1', 7448, 16, 11, 9) with examples/matlab on the path.)
% Per step the plant sends n_y doubles (the measurements) and waits for one double (the force):
% u = -(kp (y(head) - y0(head)) + kd y(frame)), saturated to [-2000, 2000] N, y0 the first frame.
% head and frame are the 1-based (MATLAB) indices `plant-server describe` prints (z_head and
% vz_frame: 11 and 9 for scenarios/pd.toml). byte_order is the scenario's
% transport.raw.byte_order, "big" (the default) or "little".
%
% Byte order: the bytes are read and written as uint8 and converted here (typecast, then
% swapbytes when the plant's order is not this machine's), because Octave's tcpclient ignores
% its ByteOrder property; MATLAB's honours it, but not for uint8, so this works in both.
% The end of the run: the plant closes the connection after its last step; the next read then
% throws (Octave: "tcpclient_read: Connection lost"), which is caught here as the normal end.
% A read that returns fewer bytes than a frame (after Timeout) is an error: a wrong n_y, or a
% plant that stopped.
  if nargin < 6, byte_order = "big"; end
  if nargin < 7, kp = 2000; end
  if nargin < 8, kd = 100; end
  lo = -2000; hi = 2000;
  [~, ~, endian] = computer();                    % 'L' or 'B': this machine's own byte order
  swap = (lower(byte_order(1)) == 'b') ~= (endian == 'B');
  t = tcpclient(host, port, "Timeout", 30);      % the plant is the server: connect to it
  frame_bytes = 8 * n_y;
  ref = [];
  samples = 0;
  while true
    try
      bytes = read(t, frame_bytes, "uint8");
    catch err                                     % the plant closed: the run is over
      if samples == 0
        error("pd_raw_tcp: the plant closed before the first frame: %s", err.message);
      end
      break;
    end
    if numel(bytes) ~= frame_bytes
      clear t
      error("pd_raw_tcp: %d bytes of a %d-byte frame (n_y = %d doubles) at sample %d within the Timeout: is n_y what `plant-server describe` says, is the run still going?", numel(bytes), frame_bytes, n_y, samples);
    end
    y = typecast(uint8(bytes(:)'), "double");
    if swap, y = swapbytes(y); end
    z = y(head);
    if isempty(ref), ref = z; end
    u = min(hi, max(lo, -(kp * (z - ref) + kd * y(frame))));
    if swap, u = swapbytes(u); end
    write(t, typecast(double(u), "uint8"));
    samples = samples + 1;
  end
  clear t
  fprintf("pd_raw_tcp: %d samples, the plant closed the connection\n", samples);
end
