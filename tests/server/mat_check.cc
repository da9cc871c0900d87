// Re-reads a .mat export with matio: prints one line per variable, "name class rows cols",
// and for double columns the first and last value, so the integration test can check the
// channel variables and the meta struct without scipy. Exit 1 when the file cannot be read.
#include <matio.h>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: mat_check FILE.mat\n");
    return 2;
  }
  mat_t* mat = Mat_Open(argv[1], MAT_ACC_RDONLY);
  if (!mat) {
    std::fprintf(stderr, "mat_check: cannot open %s\n", argv[1]);
    return 1;
  }
  std::printf("version %d\n", static_cast<int>(Mat_GetVersion(mat)));
  while (matvar_t* info = Mat_VarReadNextInfo(mat)) {
    const size_t rows = info->rank > 0 ? info->dims[0] : 0, cols = info->rank > 1 ? info->dims[1] : 0;
    std::printf("%s %d %zu %zu", info->name ? info->name : "?", static_cast<int>(info->class_type), rows, cols);
    if (info->class_type == MAT_C_DOUBLE && info->name) {
      matvar_t* v = Mat_VarRead(mat, info->name);
      if (v && v->data && rows * cols > 0) {
        const double* d = static_cast<const double*>(v->data);
        std::printf(" %.17g %.17g", d[0], d[rows * cols - 1]);
      }
      if (v) Mat_VarFree(v);
    }
    if (info->class_type == MAT_C_STRUCT) {
      const unsigned n = Mat_VarGetNumberOfFields(info);
      char* const* names = Mat_VarGetStructFieldnames(info);
      std::printf(" fields");
      for (unsigned i = 0; i < n; ++i) std::printf(" %s", names[i]);
    }
    std::printf("\n");
    Mat_VarFree(info);
  }
  Mat_Close(mat);
  return 0;
}
