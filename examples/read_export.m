% Reads a matbench CSV export in GNU Octave or MATLAB: metadata, units, channels.
%   octave --no-gui --eval "read_export('run.csv')"      (run from examples/)
function d = read_export(file)
  lines = strsplit(fileread(file), "\n");
  is_meta = strncmp(lines, "#", 1);
  meta = struct();
  for l = lines(is_meta)
    kv = regexp(l{1}, '^# (\w+): (.*)$', 'tokens', 'once');
    if ~isempty(kv), meta.(kv{1}) = kv{2}; end
  end
  header = strsplit(lines{find(~is_meta, 1)}, ",");
  % dlmread: empty fields become 0 (use the .mat export where NaN matters)
  x = dlmread(file, ",", sum(is_meta) + 1, 0);
  d = struct("meta", meta);
  for k = 1:numel(header), d.(header{k}) = x(:, k); end
  printf("%s on %s, seed %s: %d samples; units %s\n", meta.strategy, meta.sequence, meta.seed, ...
         rows(x), meta.units);
  running = d.state == 2;
  printf("mean slip while running: %.3f m/s\n", mean(d.v_slip(running)));
end
