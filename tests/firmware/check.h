/* A minimal test harness for the firmware's C tests: CHECK records a failure
 * with file:line and carries on; each test binary returns non-zero if any failed. */
#ifndef HHR_FW_CHECK_H
#define HHR_FW_CHECK_H
#include <math.h>
#include <stdio.h>

static int check_failures = 0;
#define CHECK(cond, ...)                                                 \
  do {                                                                   \
    if (!(cond)) {                                                       \
      check_failures++;                                                  \
      fprintf(stderr, "%s:%d: CHECK(%s) failed: ", __FILE__, __LINE__, #cond); \
      fprintf(stderr, __VA_ARGS__);                                      \
      fprintf(stderr, "\n");                                             \
    }                                                                    \
  } while (0)
#define CHECK_NEAR(a, b, tol, what) \
  CHECK(fabs((double)(a) - (double)(b)) <= (tol), "%s: %g vs %g (tol %g)", what, (double)(a), (double)(b), (double)(tol))
#define RUN(test)                                        \
  do {                                                   \
    int before_ = check_failures;                        \
    test();                                              \
    printf("%s %s\n", check_failures == before_ ? "ok  " : "FAIL", #test); \
  } while (0)
#endif
