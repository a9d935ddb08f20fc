/* benchctl-sil: the real firmware core + ADXL346 driver against the fake ADXL346, speaking
 * the protocol on a pseudo-terminal (software in the loop).
 *
 *   benchctl-sil [--link PATH] [--seed N] [--odr-factor F] [--no-sensor] [--fast]
 *                [--mcu-ppm PPM] [--hsi]
 *
 * Time base: a virtual MCU clock (vboard.h). While the firmware is idle it follows host time,
 * so the 2 s baud-switch fallback happens in real time. While streaming, each byte and SPI
 * transaction advances it by the modelled time (USART 10 bit times per byte + 1.1 idle bits
 * under TC pacing, SPI 8 bits per byte at the SPI clock + 1 us chip-select gap), so the END
 * line's FRAMES/TICKS matches benchctl.timing.frame_period_s for the SIL's profile. By default
 * frames are also paced in real time (the virtual clock never leads host time by more than
 * 2 ms); --fast sends them as fast as the reader takes them (TICKS are unchanged).
 * --mcu-ppm PPM: the MCU's clock runs PPM parts per million fast against host time (a crystal
 * or HSI error: baud, SPI and TICKS all follow it; the fake sensor keeps host time).
 * --hsi: the MCU reports CLK=HSI and runs USART1/SPI1 from 8 MHz (the HSI fallback). */
#define _DEFAULT_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "vboard.h"

#define OUT_CAP (1u << 20)
#define OUT_PAUSE (64u * 1024u)
#define LEAD_PS 2000000000ULL /* 2 ms */

static volatile sig_atomic_t stop_flag;
static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static unsigned char outq[OUT_CAP];
static size_t out_head, out_len; /* circular queue */
static unsigned long long out_dropped;

static void sink(void *ctx, uint8_t b)
{
    (void)ctx;
    if (out_len == OUT_CAP) { /* cannot happen while the pause threshold is honoured */
        out_dropped++;
        return;
    }
    outq[(out_head + out_len) % OUT_CAP] = b;
    out_len++;
}

static void flush_out(int fd)
{
    while (out_len) {
        size_t chunk = OUT_CAP - out_head;
        if (chunk > out_len) chunk = out_len;
        ssize_t w = write(fd, outq + out_head, chunk);
        if (w <= 0) return;
        out_head = (out_head + (size_t)w) % OUT_CAP;
        out_len -= (size_t)w;
    }
}

static uint64_t host_ps(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000000ULL + (uint64_t)ts.tv_nsec * 1000ULL;
}

static void usage(void)
{
    fprintf(stderr, "usage: benchctl-sil [--link PATH] [--seed N] [--odr-factor F] "
                    "[--no-sensor] [--fast] [--mcu-ppm PPM] [--hsi]\n");
}

/* MCU time (ps) after t ps of host time with the MCU clock ppm fast */
static uint64_t mcu_time(uint64_t t, long ppm)
{
    return (uint64_t)((unsigned __int128)t * (uint64_t)(1000000 + ppm) / 1000000u);
}

int main(int argc, char **argv)
{
    const char *link_path = NULL;
    uint32_t seed = 1;
    double factor = 0.972;
    int no_sensor = 0, fast = 0, hsi = 0;
    long ppm = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--link") && i + 1 < argc) link_path = argv[++i];
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc) seed = (uint32_t)strtoul(argv[++i], 0, 0);
        else if (!strcmp(argv[i], "--odr-factor") && i + 1 < argc) factor = atof(argv[++i]);
        else if (!strcmp(argv[i], "--no-sensor")) no_sensor = 1;
        else if (!strcmp(argv[i], "--fast")) fast = 1;
        else if (!strcmp(argv[i], "--hsi")) hsi = 1;
        else if (!strcmp(argv[i], "--mcu-ppm") && i + 1 < argc) ppm = strtol(argv[++i], 0, 10);
        else {
            usage();
            return 2;
        }
    }
    if (!(factor > 0.5 && factor < 1.5)) {
        fprintf(stderr, "benchctl-sil: --odr-factor %g outside 0.5..1.5\n", factor);
        return 2;
    }
    if (ppm < -100000 || ppm > 100000) {
        fprintf(stderr, "benchctl-sil: --mcu-ppm %ld outside -100000..100000\n", ppm);
        return 2;
    }

    int master, slave;
    char name[256];
    if (openpty(&master, &slave, name, NULL, NULL) != 0) {
        perror("benchctl-sil: openpty");
        return 1;
    }
    struct termios tio;
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    if (link_path) {
        unlink(link_path);
        if (symlink(name, link_path) != 0) {
            perror("benchctl-sil: symlink");
            return 1;
        }
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    static vboard_t vb;
    vboard_init(&vb, "host-sil", seed, sink, NULL);
    vb.sensor.clock_factor_ppm = (uint32_t)(factor * 1e6 + 0.5);
    vb.sensor.present = !no_sensor;
    vb.mcu_ppm = (int32_t)ppm;
    vboard_use_hsi(&vb, hsi);
    vboard_boot(&vb);

    printf("benchctl-sil: %s%s%s\n", name, link_path ? " -> " : "", link_path ? link_path : "");
    fflush(stdout);

    uint64_t t_start = host_ps();
    uint64_t offset = 0; /* virtual = host + offset while idle */
    unsigned char inbuf[4096];
    while (!stop_flag) {
        uint64_t host = mcu_time(host_ps() - t_start, ppm); /* host time on the MCU's clock */
        if (!fw_streaming(&vb.fw)) {
            if (vb.now_ps > host + offset) offset = vb.now_ps - host;
            vboard_idle_until(&vb, host + offset);
        }
        ssize_t r = read(master, inbuf, sizeof inbuf);
        if (r > 0) { /* through the ring, as on the board: a baud switch flushes it */
            vboard_rx(&vb, inbuf, (size_t)r);
            vboard_poll(&vb);
        }
        if (out_len < OUT_PAUSE) {
            if (fw_streaming(&vb.fw)) {
                /* run frames until the virtual clock leads host time by LEAD_PS */
                for (int k = 0; k < 64 && fw_streaming(&vb.fw) && out_len < OUT_PAUSE; k++) {
                    if (!fast && vb.now_ps > host + offset + LEAD_PS) break;
                    fw_step(&vb.fw);
                }
            } else {
                fw_step(&vb.fw);
            }
        }
        flush_out(master);
        struct pollfd pfd = {master, POLLIN | (out_len ? POLLOUT : 0), 0};
        int timeout_ms = 10;
        if (fw_streaming(&vb.fw) && out_len < OUT_PAUSE) {
            uint64_t h = mcu_time(host_ps() - t_start, ppm) + offset;
            timeout_ms = (fast || vb.now_ps <= h + LEAD_PS) ? 0 : 1;
        }
        poll(&pfd, 1, timeout_ms);
    }
    if (link_path) unlink(link_path);
    if (out_dropped) fprintf(stderr, "benchctl-sil: %llu output bytes dropped\n", out_dropped);
    close(master);
    close(slave);
    return 0;
}
