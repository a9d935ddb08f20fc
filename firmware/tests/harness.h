/* A tiny test harness: CHECK macros and a "N passed, N failed" summary. */
#ifndef HARNESS_H
#define HARNESS_H

#include <stdio.h>
#include <string.h>

static int h_passed, h_failed;

#define CHECK(cond)                                                                           \
    do {                                                                                      \
        if (cond) h_passed++;                                                                 \
        else {                                                                                \
            h_failed++;                                                                       \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                            \
        }                                                                                     \
    } while (0)

#define CHECK_EQ(a, b)                                                                        \
    do {                                                                                      \
        long long va_ = (long long)(a), vb_ = (long long)(b);                                 \
        if (va_ == vb_) h_passed++;                                                           \
        else {                                                                                \
            h_failed++;                                                                       \
            printf("FAIL %s:%d: %s == %s (%lld != %lld)\n", __FILE__, __LINE__, #a, #b, va_,  \
                   vb_);                                                                      \
        }                                                                                     \
    } while (0)

#define CHECK_STR(a, b)                                                                       \
    do {                                                                                      \
        const char *sa_ = (a), *sb_ = (b);                                                    \
        if (strcmp(sa_, sb_) == 0) h_passed++;                                                \
        else {                                                                                \
            h_failed++;                                                                       \
            printf("FAIL %s:%d: %s\n  got:  \"%s\"\n  want: \"%s\"\n", __FILE__, __LINE__, #a,  \
                   sa_, sb_);                                                                 \
        }                                                                                     \
    } while (0)

static int h_summary(void)
{
    printf("%d passed, %d failed\n", h_passed, h_failed);
    return h_failed ? 1 : 0;
}

#endif
